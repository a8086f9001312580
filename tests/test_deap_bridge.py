"""The DEAP bridge: analyse DEAP populations and HallOfFames; a user's toolbox operators in TAOptimizer."""

import concurrent.futures as cf
import math
import random

import numpy as np
import pytest
from deap import base, creator, tools

from tao_opt.adapters.deap_bridge import analyze_population, population_arrays, toolbox_operators


# Local DEAP classes: nothing registered in deap.creator, so no clash with other code.
class FitnessMax(base.Fitness):
    weights = (1.0,)


class FitnessMin(base.Fitness):
    weights = (-1.0,)


class FitnessMulti(base.Fitness):
    weights = (1.0, -1.0)


class Ind(list):
    def __init__(self, values, fitness_class=FitnessMax):
        super().__init__(values)
        self.fitness = fitness_class()


def bowl(x):
    return -float((x[0] - 0.3) ** 2 + (x[1] - 0.6) ** 2)


def population(n=40, fitness_class=FitnessMax, sign=1.0, seed=0):
    rng = np.random.default_rng(seed)
    pop = []
    for x in rng.random((n, 2)):
        ind = Ind(x.tolist(), fitness_class)
        ind.fitness.values = (sign * bowl(x),)
        pop.append(ind)
    return pop


def test_population_arrays_and_sense():
    pop = population(5)
    pop.append(Ind([0.5, 0.5]))  # never evaluated: left out
    X, y, maximize = population_arrays(pop)
    assert X.shape == (5, 2) and maximize is True
    assert y.tolist() == [ind.fitness.values[0] for ind in pop[:5]]
    _, y_min, maximize_min = population_arrays(population(5, FitnessMin, -1.0))
    assert maximize_min is False and np.allclose(y_min, -y)  # raw values, not weighted


def test_non_finite_fitness_is_left_out():
    pop = population(4)
    pop[1].fitness.values = (-math.inf,)
    X, y, _ = population_arrays(pop)
    assert len(y) == 3 and X[1].tolist() == list(pop[2])


def test_analyze_population_matches_analyze():
    from tao_opt import analyze

    pop = population(40)
    report = analyze_population(pop, bounds=[(0, 1), (0, 1)], levels=0)
    X = np.array(pop, dtype=float)
    y = np.array([ind.fitness.values[0] for ind in pop])
    direct = analyze(X, y, bounds=[(0, 1), (0, 1)], levels=0)
    assert report.best_index == direct.best_index == int(np.argmax(y))
    assert [(m.index, m.kind) for m in report.maxima] == [(m.index, m.kind) for m in direct.maxima]
    best = report.maxima[0]
    assert best.kind == "global" and best.value == pytest.approx(y.max())


def test_analyze_population_minimizing_from_weights():
    pop = population(40, FitnessMin, -1.0)
    report = analyze_population(pop, bounds=[(0, 1), (0, 1)], levels=0)
    values = np.array([ind.fitness.values[0] for ind in pop])
    assert report.best_index == int(np.argmin(values))
    assert report.maxima[0].value == pytest.approx(values.min())


def test_analyze_hall_of_fame_and_creator_classes():
    # a user's creator classes, under names no other code uses (creator names are global)
    if not hasattr(creator, "TaoBridgeFitness"):
        creator.create("TaoBridgeFitness", base.Fitness, weights=(1.0,))
        creator.create("TaoBridgeIndividual", list, fitness=creator.TaoBridgeFitness)
    pop = []
    for ind in population(30, seed=4):
        twin = creator.TaoBridgeIndividual(ind)
        twin.fitness.values = ind.fitness.values
        pop.append(twin)
    hof = tools.HallOfFame(12)
    hof.update(pop)
    X, y, _ = population_arrays(hof)
    assert len(y) == 12 and y[0] == max(ind.fitness.values[0] for ind in pop)
    report = analyze_population(hof, bounds=[(0, 1), (0, 1)], levels=0)
    assert report.best_index == 0


def test_validation():
    with pytest.raises(TypeError, match=r"individuals\[1\] must be a DEAP individual with a fitness, got list"):
        population_arrays([population(1)[0], [0.1, 0.2]])
    multi = Ind([0.1, 0.2], FitnessMulti)
    multi.fitness.values = (1.0, 2.0)
    with pytest.raises(ValueError, match=r"2-objective fitness.*single-objective"):
        population_arrays([multi])
    with pytest.raises(ValueError, match="at least one evaluated individual, got none \\(1 without"):
        population_arrays([Ind([0.1, 0.2])])
    mixed = population(2) + population(2, FitnessMin, -1.0)
    with pytest.raises(ValueError, match="different signs"):
        population_arrays(mixed)
    assert population_arrays(mixed, maximize=True)[2] is True
    short = population(2)
    short[1].pop()
    with pytest.raises(ValueError, match=r"same number of parameters, got lengths \[1, 2\]"):
        population_arrays(short)


def counting(func, calls, name):
    def wrapper(*args, **kwargs):
        calls[name] += 1
        return func(*args, **kwargs)

    return wrapper


def make_toolbox(calls):
    toolbox = base.Toolbox()
    toolbox.register("mate", counting(tools.cxBlend, calls, "mate"), alpha=0.3)
    toolbox.register("mutate", counting(tools.mutGaussian, calls, "mutate"), mu=0.0, sigma=0.05, indpb=0.5)
    toolbox.register("select", counting(tools.selTournament, calls, "select"), tournsize=3)
    toolbox.register("mutate_fine", tools.mutGaussian, mu=0.0, sigma=0.01, indpb=1.0)
    return toolbox


def test_toolbox_operators_in_taoptimizer():
    from tao_opt import TAOptimizer
    from tao_opt.adapters.runner import run
    from tao_opt.stopping.rules import MaxGenerations

    calls = {"mate": 0, "mutate": 0, "select": 0}
    toolbox = make_toolbox(calls)
    ops = toolbox_operators(toolbox)
    assert set(ops) == {"mate", "mutate", "select"}
    global_state = random.getstate()
    opt = TAOptimizer(
        [(0, 1), (0, 1)], population_size=8, seed=2, monitor=None, stop_rules=[MaxGenerations(3)],
        crossover_prob=1.0, **ops,
    )
    with cf.ThreadPoolExecutor(max_workers=2) as pool:
        run(opt, bowl, executor=pool)
    assert opt.generation >= 3
    # 2 generations bred from selected parents: 8 children each, all crossed (prob 1) and mutated
    assert calls["mutate"] >= 16 and calls["mate"] >= 8 and calls["select"] >= 2
    X, _ = opt.archive.evaluated_arrays()
    assert X.min() >= 0.0 and X.max() <= 1.0  # Gaussian mutation clipped to the bounds
    assert random.getstate() == global_state  # the user's global random stream is untouched


def test_toolbox_operators_aliases_and_errors():
    toolbox = make_toolbox({"mate": 0, "mutate": 0, "select": 0})
    ops = toolbox_operators(toolbox, mutate="mutate_fine", select=None)
    assert set(ops) == {"mate", "mutate"} and ops["mutate"].keywords["sigma"] == 0.01
    with pytest.raises(ValueError, match=r"mate='crossover': the toolbox has no callable operator registered as 'crossover'"):
        toolbox_operators(toolbox, mate="crossover")
