import random

import deap.creator
import numpy as np
import pytest

from tao_opt import Archive, SearchSpace, TAOptimizer
from tao_opt.stopping import MaxEvaluations, MaxGenerations

BOUNDS = [(-2.0, 2.0), (0.0, 10.0), (5.0, 6.0)]


def sphere(x):
    centre = np.array([0.5, 7.0, 5.2])
    scale = np.array([4.0, 10.0, 1.0])
    return -float(np.sum(((x - centre) / scale) ** 2))


def make(**kw):
    kw.setdefault("population_size", 12)
    kw.setdefault("seed", 3)
    kw.setdefault("monitor", None)
    kw.setdefault("stop_rules", [MaxEvaluations(1000)])
    return TAOptimizer(BOUNDS, **kw)


def run_generations(opt, n, func=sphere):
    for _ in range(n):
        for c in opt.ask():
            opt.tell(c, func(c.x))


def test_first_generation_is_a_latin_hypercube_in_user_units():
    opt = make(population_size=10)
    cands = opt.ask()
    assert len(cands) == 10 and {c.generation for c in cands} == {0}
    X = np.array([c.x for c in cands])
    for j, (lo, hi) in enumerate(BOUNDS):
        strata = np.floor((X[:, j] - lo) / (hi - lo) * 10).astype(int)
        assert sorted(strata) == list(range(10))  # one point per stratum: a Latin hypercube


def test_generation_waits_for_all_results_in_any_order_then_advances():
    opt = make(population_size=8, offspring_size=6)
    cands = opt.ask()
    assert opt.ask() == []  # fully handed out, waiting
    assert len(opt.pending) == 8
    for c in reversed(cands[1:]):
        opt.tell(c, sphere(c.x))
    assert opt.generation == 0 and opt.ask() == []
    opt.tell(cands[0].id, sphere(cands[0].x))
    assert opt.generation == 1 and len(opt.history) == 1
    nxt = opt.ask(4)
    assert len(nxt) == 4 and {c.generation for c in nxt} == {1}
    assert len(opt.ask()) == 2  # the rest of the offspring_size = 6


def test_ask_n_validates():
    with pytest.raises(ValueError, match="n must be an integer >= 1, got 0"):
        make().ask(0)


def test_tell_errors_name_the_candidate_and_leave_the_archive_unchanged():
    opt = make()
    cands = opt.ask()
    opt.tell(cands[0], 1.0)
    before = opt.archive.n_evaluated
    with pytest.raises(KeyError, match="candidate 999"):
        opt.tell(999, 1.0)
    with pytest.raises(ValueError, match=r"candidate 0 was already told \(evaluated, value 1.0\)"):
        opt.tell(cands[0], 2.0)
    with pytest.raises(TypeError, match="candidate 1: .*str"):
        opt.tell(cands[1], "3.2")
    with pytest.raises(TypeError, match="Candidate or its integer id"):
        opt.tell("1", 3.2)
    with pytest.raises(ValueError, match="one value per candidate"):
        opt.tell(cands[1:3], [1.0])
    # a batch with one bad member is refused whole
    with pytest.raises(TypeError, match="candidate 3"):
        opt.tell(cands[2:4], [1.0, [1, 2]])
    assert opt.archive.n_evaluated == before and opt.archive.record(2).status == "pending"
    opt.tell(cands[2:4], [1.0, 2.0])
    assert opt.archive.n_evaluated == before + 2


def test_never_asked_candidate_is_refused():
    opt = make(population_size=4)
    opt.ask(1)
    with pytest.raises(ValueError, match="candidate 1 was never asked"):
        opt.tell(1, 0.5)


@pytest.mark.parametrize("bad", [None, float("nan"), float("inf"), -np.inf])
def test_non_finite_value_fails_the_candidate_and_a_replacement_is_asked(bad):
    opt = make(population_size=6)
    cands = opt.ask()
    opt.tell(cands[0], bad)
    record = opt.archive.record(cands[0].id)
    assert record.status == "failed" and "objective value was" in record.reason
    (replacement,) = opt.ask()
    assert replacement.id == 6 and replacement.generation == 0
    for c in cands[1:] + [replacement]:
        opt.tell(c, sphere(c.x))
    assert opt.generation == 1
    X, _ = opt.archive.points()
    assert len(X) == 6 and not np.any(np.all(np.isclose(X, cands[0].x), axis=1))


def test_tell_failure_records_the_reason_and_replacements_are_limited():
    opt = make(population_size=4, max_replacements=1)
    cands = opt.ask()
    opt.tell_failure(cands[0], "solver diverged")
    opt.tell_failure(cands[1], "mesh error")
    assert opt.archive.record(cands[0].id).reason == "solver diverged"
    assert len(opt.ask()) == 1  # only one replacement allowed
    assert opt.archive.n_failed == 2


def test_global_random_state_is_neither_disturbed_nor_used():
    random.seed(1234)
    expected = [random.random() for _ in range(3)]
    random.seed(1234)
    first = make(seed=11)
    run_generations(first, 3)
    assert [random.random() for _ in range(3)] == expected
    random.seed(999)  # a different global state must not change the optimizer's stream
    second = make(seed=11)
    random.random()
    run_generations(second, 3)
    X1, _ = first.archive.evaluated_arrays()
    X2, _ = second.archive.evaluated_arrays()
    np.testing.assert_array_equal(X1, X2)


def test_own_stream_is_one_sequence_for_the_optimizer_and_deap():
    """Inside active(), the yielded stream and DEAP's global draws continue each other (no repeated numbers)."""
    from tao_opt.ga.operators import OwnRandom

    reference = random.Random(42)
    expected = [reference.random() for _ in range(4)]
    stream = OwnRandom(42)
    with stream.active() as rand:
        drawn = [rand.random(), random.random(), rand.random(), random.random()]
    assert drawn == expected
    with stream.active() as rand:  # and the next block goes on from there
        assert rand.random() == reference.random()


def test_two_interleaved_optimizers_match_separate_runs_and_leave_creator_alone():
    names_before = set(vars(deap.creator))
    alone = make(seed=5)
    run_generations(alone, 3)
    a, b = make(seed=5), make(seed=6)
    for _ in range(3):
        ca, cb = a.ask(), b.ask()
        for x, y in zip(ca, cb):
            a.tell(x, sphere(x.x))
            b.tell(y, sphere(y.x))
    np.testing.assert_array_equal(a.archive.evaluated_arrays()[0], alone.archive.evaluated_arrays()[0])
    assert not np.array_equal(a.archive.evaluated_arrays()[0], b.archive.evaluated_arrays()[0])
    assert set(vars(deap.creator)) == names_before


@pytest.mark.parametrize("maximize", [True, False])
def test_elitist_selection_keeps_the_best_and_improves(maximize):
    sign = 1 if maximize else -1
    opt = make(maximize=maximize, population_size=16)
    run_generations(opt, 8, func=lambda x: sign * sphere(x))
    best = opt.best_values
    steps = np.diff(best) * sign
    assert np.all(steps >= 0)
    assert sign * best[-1] > sign * best[0]
    assert sign * opt.best.value == pytest.approx(sign * best[-1])
    # the survivors stored for the next generation are exactly the 16 best evaluations
    state = opt.archive.get_meta("ga_state")
    X, y = opt.archive.evaluated_arrays()
    ids = [r.id for r in opt.archive.records(status="evaluated")]
    order = np.argsort(-sign * y, kind="stable")
    assert sorted(state["population"]) == sorted(ids[i] for i in order[:16])


def test_tournament_selection_keeps_the_elite():
    opt = make(selection="tournament", population_size=16)
    run_generations(opt, 6)
    assert np.all(np.diff(opt.best_values) >= 0)
    state = opt.archive.get_meta("ga_state")
    X, y = opt.archive.evaluated_arrays()
    best_id = [r.id for r in opt.archive.records(status="evaluated")][int(np.argmax(y))]
    assert best_id in state["population"]


def test_no_candidate_copies_an_evaluated_point():
    opt = make(population_size=10, crossover_prob=0.0, mutation_prob=0.01)  # copies would be frequent
    run_generations(opt, 6)
    merged = opt.archive.cleaned()
    assert merged.counts.max() == 1 and merged.y.size == opt.archive.n_evaluated


def test_prior_points_join_the_archive_and_selection():
    opt = make(population_size=6)
    (prior_id,) = opt.tell_prior([[0.5, 7.0, 5.2]], [0.0])  # the optimum of sphere
    assert opt.archive.record(prior_id).source == "prior"
    run_generations(opt, 1)
    assert prior_id in opt.archive.get_meta("ga_state")["population"]
    assert opt.best.value == 0.0 and opt.n_evaluations == 6
    with pytest.raises(ValueError, match="outside its bounds"):
        opt.tell_prior([[9.0, 1.0, 5.5]], [1.0])


def test_steady_state_always_asks_and_counts_generations_by_results():
    opt = make(mode="steady-state", population_size=5)
    first = opt.ask(3)
    assert len(first) == 3
    more = [opt.ask()[0] for _ in range(5)]  # more than the initial 5 while none is told
    assert len({c.id for c in first + more}) == 8
    for c in first + more:
        opt.tell(c, sphere(c.x))
    assert opt.generation == 1 and len(opt.history) == 1
    for _ in range(12):
        (c,) = opt.ask()
        opt.tell(c, sphere(c.x))
    assert opt.generation == 4  # 20 results / 5
    assert np.all(np.diff(opt.best_values) >= 0)


def test_same_seed_same_run_other_seed_other_run():
    a, b, c = make(seed=1), make(seed=1), make(seed=2)
    for opt in (a, b, c):
        run_generations(opt, 2)
    np.testing.assert_array_equal(a.archive.evaluated_arrays()[0], b.archive.evaluated_arrays()[0])
    assert not np.allclose(a.archive.evaluated_arrays()[0], c.archive.evaluated_arrays()[0])


def test_resume_checks_settings_and_asks_pending_candidates_again(tmp_path):
    path = tmp_path / "run.sqlite"
    opt = make(archive=path)
    run_generations(opt, 2)
    asked = opt.ask()
    opt.tell(asked[0], sphere(asked[0].x))
    opt.archive.close()
    with pytest.raises(ValueError, match="population_size: stored 12, given 20"):
        make(archive=path, population_size=20)
    with pytest.raises(ValueError, match="seed=4 differs"):
        make(archive=path, seed=4)
    resumed = make(archive=path, seed=None)
    again = resumed.ask()
    assert [c.id for c in again] == [c.id for c in asked[1:]]
    np.testing.assert_array_equal(again[0].x, asked[1].x)
    assert resumed.generation == 2 and resumed.n_evaluations == 2 * 12 + 1
    # the run went on: a pending candidate from before the crash may be told without being asked again
    resumed.tell(again[0], 0.0)


def test_invalid_settings_name_the_argument():
    with pytest.raises(ValueError, match="population_size must be an integer >= 2, got 1"):
        make(population_size=1)
    with pytest.raises(ValueError, match="mode must be one of"):
        make(mode="async")
    with pytest.raises(ValueError, match="crossover_prob must be a probability"):
        make(crossover_prob=1.5)
    with pytest.raises(ValueError, match="mate must be callable"):
        make(mate=3)
    with pytest.raises(ValueError, match="stop_rules must hold StopRule"):
        make(stop_rules=[lambda run: True])
    with pytest.raises(ValueError, match="'x1'"):
        TAOptimizer([(0, 1), (1, 0)])


def test_stop_rules_are_read_by_stop():
    opt = make(population_size=5, stop_rules=[MaxGenerations(2)])
    while not opt.stop():
        for c in opt.ask():
            opt.tell(c, sphere(c.x))
    decision = opt.stop()
    assert decision.rules == ["max-generations", "final-answer"] and opt.n_evaluations == 10


def test_tell_prior_returns_one_id_per_point_in_order_failed_included():
    opt = TAOptimizer([(0, 1)] * 2, seed=0, monitor=None)
    ids = opt.tell_prior([[0.1, 0.1], [0.2, 0.2], [0.3, 0.3]], [1.0, float("nan"), 3.0])
    assert [opt.archive.record(i).status for i in ids] == ["evaluated", "failed", "evaluated"]
    np.testing.assert_array_equal(opt.archive.record(ids[1]).x, [0.2, 0.2])


def test_resume_with_another_duplicate_tolerance_is_refused(tmp_path):
    path = tmp_path / "run.sqlite"
    TAOptimizer([(0, 1)] * 2, seed=0, monitor=None, archive=path).archive.close()
    with pytest.raises(ValueError, match="duplicate_tol: stored 1e-09, given 0.001"):
        TAOptimizer([(0, 1)] * 2, seed=0, monitor=None, archive=path, duplicate_tol=1e-3)


def test_maximize_must_be_a_bool():
    with pytest.raises(ValueError, match="maximize must be True or False, got 'no'"):
        TAOptimizer([(0, 1)] * 2, maximize="no")


def test_a_design_of_experiments_table_seeds_the_run(tmp_path):
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 1, (30, 2))
    X[0] = [0.3, 0.3]  # the table already holds the optimum
    y = -np.sum((X - 0.3) ** 2, axis=1)
    path = tmp_path / "doe.csv"
    path.write_text("a,b,f\n" + "".join(f"{float(a)!r},{float(b)!r},{float(v)!r}\n" for (a, b), v in zip(X, y)))
    space = SearchSpace.from_bounds([(0, 1), (0, 1)], names=["a", "b"])
    opt = TAOptimizer(space, population_size=10, seed=0, monitor=None, archive=Archive.from_csv(path, objective="f", space=space))
    for c in opt.ask():
        opt.tell(c, -float(np.sum((c.x - 0.3) ** 2)))
    assert opt.best.id == 0 and opt.best.value == 0.0  # the table's point is the best so far
    assert 0 in [ind.record_id for ind in opt._population]  # and a parent of the next generation
    assert opt.n_evaluations == 10  # the table does not count against the budget


def test_a_candidate_of_another_optimizer_is_refused():
    a = TAOptimizer([(0, 1), (0, 1)], seed=1)
    b = TAOptimizer([(0, 1), (0, 1)], seed=2)
    ca, cb = a.ask(), b.ask()
    with pytest.raises(ValueError, match="created by another optimizer"):
        a.tell(cb[0], 123.0)  # same id 0, another x: it was stored at a's point before
    with pytest.raises(ValueError, match="created by another optimizer"):
        a.tell([ca[1], cb[0]], [1.0, 2.0])
    assert a.archive.n_evaluated == 0
    a.tell(ca[0], 1.0)
    a.tell(int(ca[1].id), 2.0)  # an id is taken as this optimizer's
    assert a.archive.n_evaluated == 2
