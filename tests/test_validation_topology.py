"""Issue 4's validation: the whole loop (GA, topology monitor and stop rule, recommendation, follow-up stage)
on seeded synthetic landscapes."""

from __future__ import annotations

import numpy as np
import pytest

from tao_opt.analysis import analyze
from tao_opt.archive import Archive
from tao_opt.decisions import Recommendation, recommend
from tao_opt.ga.optimizer import TAOptimizer
from tao_opt.monitor import TopologyMonitor
from tao_opt.space import SearchSpace
from tao_opt.stages import RidgelineExtrapolation, make_stage
from tao_opt.stopping import MaxEvaluations
from tao_opt.stopping.topology import TopologyConvergence

R = Recommendation
SINGLE_MAXIMUM = (R.GRADIENT_ASCENT,)


def run_ga(bounds, f, *, budget, seed, population_size=20):
    opt = TAOptimizer(bounds, population_size=population_size, seed=seed, monitor=TopologyMonitor(), follow_up=False,
                      stop_rules=[TopologyConvergence(), MaxEvaluations(budget)])  # the GA phase only
    while not opt.stop():
        cs = opt.ask()
        opt.tell(cs, [f(c.x) for c in cs])
    return opt


def run_stage(stage, f):
    while not stage.stop():
        cs = stage.ask()
        if not cs:
            break
        stage.tell(cs, [f(c.x) for c in cs])
    return stage


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noisy_bowl_4d_stops_early_with_gradient_ascent_and_the_stage_improves(seed):
    rng = np.random.default_rng(100 + seed)
    f0 = lambda x: 1.0 - float(np.sum((np.asarray(x) - 0.6) ** 2))
    f = lambda x: f0(x) + 0.01 * rng.standard_normal()
    opt = run_ga([(0, 1)] * 4, f, budget=600, seed=seed)  # a guard: the assertion is a stop before 500
    assert opt.stop().rules == ["topology-convergence", "final-answer"]
    assert opt.n_evaluations < 500
    assert opt.recommendation == R.GRADIENT_ASCENT
    ga_best = opt.best
    stage = run_stage(opt.next_stage(), f)
    assert stage.stop()
    assert f0(stage.best.x) > f0(ga_best.x)
    assert f0(stage.best.x) > 1.0 - 0.01  # within one noise level of the optimum
    # the stage wrote into the run's archive
    assert {r.source for r in opt.archive.records()[-stage.n_evaluations:]} == {"gradient-ascent"}


def jittered_grid(rng, n_side, lo, hi, dim=2):
    g = lo + (np.arange(n_side) + 0.5) / n_side * (hi - lo)
    grid = np.stack(np.meshgrid(*[g] * dim, indexing="ij"), axis=-1).reshape(-1, dim)
    return grid + rng.uniform(-0.25, 0.25, grid.shape) * (hi - lo) / n_side


@pytest.mark.parametrize("seed", [0, 1])
def test_maximum_outside_the_sampled_subbox_gives_ridgeline_and_the_stage_goes_there(seed):
    rng = np.random.default_rng(200 + seed)
    space = SearchSpace.from_bounds([(0, 1)] * 2)
    f0 = lambda x: -float(np.sum((np.asarray(x) - 0.8) ** 2))
    f = lambda x: f0(x) + 0.002 * rng.standard_normal()
    X = jittered_grid(rng, 12, 0.0, 0.5)
    X = np.vstack([X, np.clip(X[:30] + 1e-4 * rng.standard_normal((30, 2)), 0, 1)])  # close pairs: N_L is known
    archive = Archive(space=space)
    archive.add_evaluated(X, [f(x) for x in X])
    report = archive.analyze(maximize=True, levels=0, noise_multiples=(2.0,), compute_mds=False)
    advice = recommend(report)
    assert advice == R.RIDGELINE
    stage = make_stage(advice, archive=archive, space=space, maximize=True, report=report, seed=seed)
    assert isinstance(stage, RidgelineExtrapolation)
    asked = []
    while not stage.stop():
        cs = stage.ask()
        if not cs:
            break
        asked += [c.x for c in cs]
        stage.tell(cs, [f(c.x) for c in cs])
    asked = np.array(asked)
    t_data = (space.normalize(X) - stage.origin) @ stage.direction
    t_asked = (space.normalize(asked) - stage.origin) @ stage.direction
    assert t_asked.max() > t_data.max() + 0.2  # candidates beyond the data
    start = report.X[report.best_index]
    assert f0(stage.best.x) > f0(start) + 0.1
    assert f0(stage.best.x) > -0.01


def rastrigin(x):
    x = np.asarray(x)
    return -float(20 + np.sum(x**2 - 10 * np.cos(2 * np.pi * x)))


def five_peaks(x):
    centres = np.array([[0.2, 0.2], [0.8, 0.2], [0.5, 0.5], [0.2, 0.8], [0.8, 0.8]])
    heights = np.array([1.0, 0.98, 0.99, 0.97, 0.985])
    d2 = np.sum((np.asarray(x) - centres) ** 2, axis=1)
    return float(np.max(heights * np.exp(-d2 / 0.01)))


@pytest.mark.parametrize("name,f0,bounds,sigma", [
    ("rastrigin", rastrigin, [(-5.12, 5.12)] * 2, 0.1),
    ("five-peaks", five_peaks, [(0, 1)] * 2, 0.005),
])
@pytest.mark.parametrize("seed", [0, 1])
def test_multimodal_never_stops_with_a_single_maximum_verdict(name, f0, bounds, sigma, seed):
    rng = np.random.default_rng(300 + seed)
    f = lambda x: f0(x) + sigma * rng.standard_normal()
    opt = run_ga(bounds, f, budget=600, seed=seed, population_size=30)
    assert opt.stop().rules == ["max-evaluations", "final-answer"]
    assert opt.recommendation in (R.CONTINUE_GA, R.MULTISTART)
    last = opt.history[-1]
    assert last["persistent_exact"] is not None and last["persistent_exact"] >= 2




@pytest.mark.parametrize("seed", [0, 1, 2])
def test_maximum_beyond_the_box_bound_gives_expand_bounds(seed):
    rng = np.random.default_rng(400 + seed)
    f0 = lambda x: -float(np.sum((np.asarray(x) - np.array([1.3, 0.5])) ** 2))
    f = lambda x: f0(x) + 0.002 * rng.standard_normal()
    opt = run_ga([(0, 1)] * 2, f, budget=500, seed=seed)
    advice = opt.recommendation
    if advice == R.GRADIENT_ASCENT:
        # the GA stopped on one maximum short of the face: carry out the advice, then ask again
        run_stage(opt.next_stage(), f)
        advice = recommend(opt.analyze(levels=0, noise_multiples=(2.0,), compute_mds=False))
    else:
        assert opt.next_stage() is None  # nothing to carry out inside this box
    assert advice == R.EXPAND_BOUNDS
    assert advice.direction[0] > 0.9  # outward through the x0 = 1 face


def test_sampled_bound_data_gives_expand_bounds():
    rng = np.random.default_rng(5)
    X = jittered_grid(rng, 12, 0.0, 1.0)
    X = np.clip(np.vstack([X, X[:30] + 1e-4 * rng.standard_normal((30, 2))]), 0, 1)
    y = -np.sum((X - np.array([1.3, 0.5])) ** 2, axis=1) + 0.002 * rng.standard_normal(X.shape[0])
    report = analyze(X, y, bounds=[(0, 1)] * 2, levels=0, noise_multiples=(2.0,), compute_mds=False)
    assert recommend(report) == R.EXPAND_BOUNDS


@pytest.mark.parametrize("seed", [0, 2])
def test_maximum_just_inside_the_bound_is_not_expand_bounds(seed):
    rng = np.random.default_rng(500 + seed)
    f0 = lambda x: -float(np.sum((np.asarray(x) - np.array([0.97, 0.5])) ** 2))
    f = lambda x: f0(x) + 0.002 * rng.standard_normal()
    opt = run_ga([(0, 1)] * 2, f, budget=500, seed=seed)
    assert opt.recommendation != R.EXPAND_BOUNDS
