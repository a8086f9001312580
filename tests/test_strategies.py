"""The GA's strategies (generational, steady-state) and its failure-replacement rule."""

import logging

import numpy as np
import pytest

from tao_opt import SearchSpace, TAOptimizer, maximize
from tao_opt.ga.replacement import FailureReplacement
from tao_opt.ga.strategies import GAMode, Generational, SteadyState, make_strategy
from tao_opt.stopping import MaxEvaluations

BOX = [(-1.0, 1.0), (0.0, 2.0)]


def bowl(x):
    return float(-np.sum((np.asarray(x) - [0.3, 1.2]) ** 2))


def make(**kw):
    kw.setdefault("population_size", 6)
    kw.setdefault("seed", 11)
    kw.setdefault("monitor", None)
    kw.setdefault("stop_rules", [MaxEvaluations(10_000)])
    return TAOptimizer(BOX, **kw)


def test_the_mode_setting_chooses_the_strategy_and_an_unknown_mode_is_refused():
    assert isinstance(make()._strategy, Generational) and make().mode == "generational"
    steady = make(mode="steady-state")
    assert isinstance(steady._strategy, SteadyState) and steady._strategy.mode is GAMode.STEADY_STATE
    with pytest.raises(ValueError, match="mode must be one of 'generational', 'steady-state'; got 'batch'"):
        make_strategy("batch", steady)


def _trace(mode, n):
    """Asked ids and coordinates of a run with a failure every 5th candidate."""
    opt = make(mode=mode)
    out = []
    for _ in range(12):
        cands = opt.ask(n)
        out += [(c.id, c.x.tobytes()) for c in cands]
        for c in reversed(cands):
            opt.tell(c, None if c.id % 5 == 2 else bowl(c.x))
    return out, [dict(r) for r in opt.history]


@pytest.mark.parametrize("mode, n", [("generational", None), ("generational", 2), ("steady-state", 3)])
def test_same_seed_same_candidates_with_failures(mode, n):
    first, again = _trace(mode, n), _trace(mode, n)
    assert len(first[0]) >= 20 and len(first[1]) >= 2 and first == again


def test_steady_state_population_is_the_best_told_so_far():
    opt = make(mode="steady-state", population_size=5)
    told = []
    for _ in range(23):
        (c,) = opt.ask(1)
        value = None if c.id % 7 == 3 else bowl(c.x)
        opt.tell(c, value)
        if value is not None:
            told.append(value)
    kept = sorted(ind.fitness.values[0] for ind in opt._population)
    assert kept == sorted(told)[-5:]
    assert opt.generation == 23 // 5  # a generation every population_size results, failures included


def test_generational_failures_are_replaced_up_to_the_limit_within_the_generation():
    opt = make(population_size=6, max_replacements=1)
    first = opt.ask()
    assert len(first) == 6
    opt.tell(first[0], None)  # replaced: one fresh candidate of generation 0
    (fresh,) = opt.ask()
    assert fresh.generation == 0 and fresh.id == 6
    opt.tell(first[1], float("nan"))  # the limit (1) is reached: not replaced
    assert opt.ask() == []
    for c in first[2:] + [fresh]:
        opt.tell(c, bowl(c.x))
    assert opt.generation == 1 and opt.history[0].n_evaluations == 7
    assert len(opt.ask()) == 6 and len(opt.archive) == 13  # the next generation: no leftover replacement


def test_replacement_draw_is_a_function_of_seed_generation_and_index(caplog):
    space = SearchSpace.from_bounds(BOX)

    def breed(parents, n, rand):
        raise AssertionError("generation 0 samples uniformly, it does not breed")

    rule = FailureReplacement(seed=5, limit=2)
    a = rule.draw(0, 1, [], space, breed)
    assert a.shape == (1, 2) and np.all((a >= space.lower) & (a <= space.upper))
    np.testing.assert_array_equal(a, FailureReplacement(seed=5, limit=2).draw(0, 1, [], space, breed))
    assert not np.array_equal(a, rule.draw(0, 0, [], space, breed))
    assert not np.array_equal(a, FailureReplacement(seed=6, limit=2).draw(0, 1, [], space, breed))
    with caplog.at_level(logging.WARNING, logger="tao_opt.ga"):
        assert rule.allowed(3, 1) and not rule.allowed(3, 2) and not rule.allowed(3, 5)
        assert not rule.allowed(4, 2)
    warnings = [r.getMessage() for r in caplog.records if "replacement limit" in r.getMessage()]
    assert warnings == [
        "generation 3: replacement limit 2 reached; later failed candidates are not replaced",
        "generation 4: replacement limit 2 reached; later failed candidates are not replaced",
    ]


def test_steady_state_default_ask_is_one_candidate_with_a_budget_too():
    # before the fix, with max_evaluations set, ask() handed out the whole budget at once: every child
    # bred from the first population, no selection, and the monitor's replicates never went out
    opt = TAOptimizer(BOX, mode="steady-state", population_size=6, seed=3, max_evaluations=120)
    assert len(opt.ask()) == 1 and len(opt.ask()) == 1


def test_steady_state_maximize_evolves_and_evaluates_the_replicates():
    def noisy(x, rng=np.random.default_rng(5)):
        return bowl(x) + 0.01 * rng.standard_normal()

    res = maximize(noisy, BOX, max_evaluations=400, seed=2, mode="steady-state", progress=False)
    records = res.optimizer.archive.records()
    replicates = [r for r in records if r.source == "replicate"]
    assert replicates and all(r.status == "evaluated" for r in replicates)
    assert not [r for r in records if r.status == "pending"]
    # selection works: the answer is near the optimum, far better than the first population's best
    first = max(r.value for r in records[:6])
    assert np.linalg.norm(res.x - [0.3, 1.2]) < 0.1 and -res.fun < -first
