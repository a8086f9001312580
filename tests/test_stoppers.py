"""TopologyStopper and its pycma / Optuna / pymoo hooks, against the real packages."""

from __future__ import annotations

import numpy as np
import pytest

from tao_opt import Archive, TAOptimizer
from tao_opt.adapters.stoppers import OptunaCallback, PycmaCallback, TopologyStopper
from tao_opt.monitor import TopologyMonitor
from tao_opt.stopping import MaxGenerations
from tao_opt.stopping.topology import TopologyConvergence

BOX = [(-1.0, 1.0), (-1.0, 1.0)]
OPTIMUM = np.array([0.3, -0.2])
NOISE = 0.01


def noisy_bowl(seed: int):
    """A unimodal noisy objective to minimise: |x - x*|^2 + N(0, NOISE^2)."""
    rng = np.random.default_rng(seed)

    def f(x) -> float:
        return float(np.sum((np.asarray(x, dtype=float) - OPTIMUM) ** 2) + NOISE * rng.normal())

    return f


def _strip(rows):
    return [{k: v for k, v in r.items() if k != "analysis_seconds"} for r in rows]


def _assert_same_rows(a, b):
    """Rows equal field by field; floats to 1e-12 (summation order may differ in the last digit)."""
    assert len(a) == len(b)
    for ra, rb in zip(_strip(a), _strip(b)):
        assert set(ra) == set(rb)
        for key, value in ra.items():
            if isinstance(value, float):
                assert rb[key] == pytest.approx(value, rel=1e-12, abs=1e-300), key
            else:
                assert rb[key] == value, key


#: The stopper's own rule (it cannot ask for replicates, so the count and the stall of the best value decide);
#: the GA compared with it is given the same rule.
STOPPER_RULE = dict(basin=False, stall=True)


def _ga_run(population: int = 12, seed: int = 3, max_generations: int = 30):
    f = noisy_bowl(1)
    # no replicates: the stopper watching the same evaluations cannot ask for any
    opt = TAOptimizer(BOX, population_size=population, seed=seed, maximize=False, follow_up=False,
                      monitor=TopologyMonitor(replicate_budget=0),
                      stop_rules=[TopologyConvergence(**STOPPER_RULE), MaxGenerations(max_generations)])
    decisions = []
    while not opt.stop():
        batch = opt.ask()
        opt.tell(batch, [f(c.x) for c in batch])
        decisions.append(opt.stop().rules)
    return opt, decisions


@pytest.fixture(scope="module")
def ga_run():
    return _ga_run()


def _batches(opt):
    """The GA's evaluations, generation by generation, in the order they were made."""
    records = opt.archive.records()
    return [[r for r in records if r.generation == g] for g in range(opt.generation)]


# ---------------------------------------------------------------------- same decision as tao-opt


def test_stopper_reproduces_taoptimizer_rows_and_decisions(ga_run):
    opt, decisions = ga_run
    assert decisions[-1] == ["topology-convergence", "final-answer"]  # the GA stopped on topology, not on the limit
    decisions = [[r for r in d if r != "final-answer"] for d in decisions]
    assert opt.generation < 30
    stopper = TopologyStopper(BOX, maximize=False, batch_size=opt.population_size,
                              monitor=TopologyMonitor(replicate_budget=0), rule=TopologyConvergence(**STOPPER_RULE))
    mine = []
    for batch in _batches(opt):
        rows = stopper.observe_batch([r.x for r in batch], [r.value for r in batch])
        assert len(rows) == 1
        mine.append(stopper.stop().rules)
    assert _strip(stopper.history) == _strip(opt.history)
    assert mine == decisions
    assert stopper.best_values == opt.best_values
    assert stopper.recommendation == opt.recommendation
    assert stopper.recommendation.recommendation.value == opt.history[-1]["recommendation"]
    assert np.allclose(stopper.best.x, opt.best.x) and stopper.best.value == opt.best.value


def test_stopper_decision_equals_rule_on_taoptimizer_history(ga_run):
    """The same rule applied to the GA's history and to the stopper's gives the same reason."""
    opt, _ = ga_run
    rule_ga = TopologyConvergence(generations=1, **STOPPER_RULE)
    rule_stopper = TopologyConvergence(generations=1, **STOPPER_RULE)
    stopper = TopologyStopper(BOX, maximize=False, rule=rule_stopper)
    replay = TAOptimizer(BOX, population_size=opt.population_size, seed=3, maximize=False, stop_rules=[],
                         monitor=TopologyMonitor(replicate_budget=0))
    f = noisy_bowl(1)
    stops = 0
    for _ in range(opt.generation):
        batch = replay.ask()
        values = [f(c.x) for c in batch]
        replay.tell(batch, values)
        stopper.observe_batch([c.x for c in batch], values)
        stopper.end_generation()
        ga_reason, my_reason = rule_ga.check(replay), stopper.stop().reasons
        assert (ga_reason is None) == (len(my_reason) == 0)
        if ga_reason is not None:
            stops += 1
            assert my_reason[0].figures == ga_reason.figures
            assert my_reason[0].message == ga_reason.message
    assert stops >= 1  # the comparison of reasons was exercised
    # the monitor on the same cleaned points writes the same row
    merged = replay.archive.cleaned()
    row = TopologyMonitor(replicate_budget=0).diagnose(merged.X, merged.y, space=replay.space, maximize=False, generation=0)
    assert _strip([row])[0].items() <= _strip(stopper.history)[-1].items()


# ---------------------------------------------------------------------- feeding


def test_batches_make_generations_and_failures_are_counted():
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (25, 2))
    values = [-float(np.sum(x**2)) for x in X]
    values[3] = float("nan")
    values[7] = None
    stopper = TopologyStopper(BOX, batch_size=10)
    rows = stopper.observe_batch(X, values)
    assert [r["generation"] for r in rows] == [0, 1]
    assert [r["n_evaluations"] for r in rows] == [10, 20]
    assert [r["n_points"] for r in rows] == [8, 18]  # two failures never enter the data
    assert stopper.n_pending == 5 and stopper.generation == 2 and stopper.n_evaluations == 25
    assert stopper.archive.n_failed == 2
    reasons = [r.reason for r in stopper.archive.records(status="failed")]
    assert reasons == ["objective returned a non-finite value nan", "objective returned None"]  # the shared reasons
    last = stopper.end_generation()
    assert last["generation"] == 2 and last["n_points"] == 23
    assert stopper.end_generation() is None  # nothing new: no empty generation
    assert stopper.observe(X[0], 1.0) is None and stopper.n_pending == 1


def test_duplicates_are_merged_as_taoptimizer_merges_them():
    rng = np.random.default_rng(1)
    X = rng.uniform(-1, 1, (20, 2))
    stopper = TopologyStopper(BOX)
    stopper.observe_batch(X, np.zeros(20))
    stopper.observe_batch(X[:5], np.ones(5))  # five repeats
    row = stopper.end_generation()
    assert row["n_points"] == 20 and stopper.n_evaluations == 25
    merged = stopper.archive.cleaned()
    assert sorted(merged.counts.tolist()) == [1] * 15 + [2] * 5
    assert np.allclose(np.sort(merged.y)[-5:], 0.5)


def test_without_bounds_the_data_range_normalises():
    """No bounds: distances in the data's range, so an affine change of units changes nothing."""
    f = noisy_bowl(2)
    rng = np.random.default_rng(5)
    X = rng.uniform(-1, 1, (60, 2))
    X = np.vstack([X, X[:15] + 0.003])  # close pairs: the noise level is estimable
    y = [f(x) for x in X]
    a = TopologyStopper(maximize=False)
    b = TopologyStopper(maximize=False)
    a.observe_batch(X, y)
    b.observe_batch(100.0 * X + 7.0, y)
    ra, rb = _strip([a.end_generation()])[0], _strip([b.end_generation()])[0]
    assert ra.pop("box_distance") is None and rb.pop("box_distance") is None  # no box: no expand-bounds
    # the points to evaluate again are the same points, in each run's units
    assert np.allclose(100.0 * np.asarray(ra.pop("replicate_x")) + 7.0, rb.pop("replicate_x"))
    assert np.allclose(100.0 * np.asarray(ra.pop("best_x")) + 7.0, rb.pop("best_x"))
    assert ra["best_on_bounds"] is False and ra["noise_level"] > 0
    for key, value in ra.items():
        if isinstance(value, float):
            assert rb[key] == pytest.approx(value, rel=1e-9), key
        else:
            assert rb[key] == value, key
    assert a.space is None and a.archive.dim == 2


def test_sqlite_archive_resumes_history_and_counts(tmp_path):
    path = tmp_path / "run.sqlite"
    rng = np.random.default_rng(3)
    X = rng.uniform(-1, 1, (34, 2))
    y = [-float(np.sum(x**2)) for x in X]
    first = TopologyStopper(BOX, batch_size=15, archive=path)
    first.observe_batch(X, y)
    first.archive.close()
    again = TopologyStopper(BOX, batch_size=15, archive=path)
    assert again.generation == 2 and again.n_evaluations == 34 and again.n_pending == 4
    assert _strip(again.history) == _strip(first.history)
    assert len(again.observe_batch(X[:11] * 0.5, y[:11])) == 1  # 4 + 11 = one more generation
    with pytest.raises(ValueError, match="maximize=False differs"):
        TopologyStopper(BOX, maximize=False, archive=path)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"batch_size": 0}, "batch_size must be an integer >= 1 or None, got 0"),
        ({"batch_size": 2.5}, "batch_size must be an integer >= 1"),
        ({"rule": "topology"}, "rule must be a StopRule"),
        ({"rule": []}, "at least one StopRule"),
        ({"archive": 3}, "archive must be an Archive"),
        ({"monitor": object()}, "monitor must have a diagnose"),
    ],
)
def test_bad_arguments_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TopologyStopper(BOX, **kwargs)


def test_bad_pairs_are_refused_and_nothing_is_recorded():
    stopper = TopologyStopper(BOX)
    with pytest.raises(ValueError, match="outside its bounds"):
        stopper.observe_batch([[0.0, 0.0], [2.0, 0.0]], [1.0, 2.0])
    with pytest.raises(ValueError, match="one value per point: got 2 points and 1 values"):
        stopper.observe_batch([[0.0, 0.0], [0.5, 0.0]], [1.0])
    with pytest.raises(TypeError, match="real number"):
        stopper.observe([0.0, 0.0], "high")
    assert len(stopper.archive) == 0 and stopper.n_evaluations == 0
    free = TopologyStopper()
    free.observe([0.0, 1.0, 2.0], 1.0)
    with pytest.raises(ValueError, match=r"shape \(M, 3\)"):
        free.observe([0.0, 1.0], 1.0)


class _FailingOnceMonitor:
    """A stopper's default monitor whose analysis raises at the ``fail_at``-th call (a bug, out of memory...)."""

    def __init__(self, fail_at: int):
        from tao_opt.adapters.stoppers import _default_monitor

        self.inner, self.calls, self.fail_at = _default_monitor(), 0, fail_at

    def __getattr__(self, name):
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def diagnose(self, *args, **kwargs):
        self.calls += 1
        if self.calls == self.fail_at:
            raise RuntimeError("analysis failed")
        return self.inner.diagnose(*args, **kwargs)


@pytest.mark.parametrize("own_monitor", [True, False])
def test_a_batch_whose_analysis_fails_is_undone_whole(tmp_path, own_monitor):
    """observe_batch records nothing when it raises, also when the batch completed generations before the error."""
    rng = np.random.default_rng(0)
    X, y = rng.uniform(-1, 1, size=(30, 2)), rng.uniform(size=30)
    path = tmp_path / "s.sqlite"
    stopper = TopologyStopper(BOX, batch_size=10, archive=path, monitor=_FailingOnceMonitor(2) if own_monitor else None)
    if not own_monitor:  # the default monitor, failing at the analysis of the 2nd generation of the batch
        real, calls = stopper.monitor.diagnose, []

        def diagnose(*args, **kwargs):
            calls.append(1)
            if len(calls) == 2:
                raise RuntimeError("analysis failed")
            return real(*args, **kwargs)

        stopper.monitor.diagnose = diagnose
    with pytest.raises(RuntimeError, match="analysis failed"):
        stopper.observe_batch(X, y)
    assert len(stopper.archive) == 0 and stopper.n_evaluations == 0 and stopper.n_pending == 0
    assert stopper.generation == 0 and stopper.history == [] and stopper.archive.history() == []
    if not own_monitor:
        assert stopper.monitor.last_advice is None  # the undone generation's verdict is not kept
    again = TopologyStopper(BOX, batch_size=10, archive=path)
    assert len(again.archive) == 0 and again.generation == 0  # nothing reached the file either
    again.archive.close()
    rows = stopper.observe_batch(X, y)  # the retry records each evaluation once
    assert len(rows) == 3 and len(stopper.archive) == 30 and stopper.n_evaluations == 30
    assert [r["n_evaluations"] for r in stopper.history] == [10, 20, 30]


def test_recommendation_before_any_generation_analyses_now():
    rng = np.random.default_rng(4)
    X = rng.uniform(-1, 1, (40, 2))
    stopper = TopologyStopper(BOX)
    stopper.observe_batch(X, [-float(np.sum((x - 0.2) ** 2)) for x in X])
    advice = stopper.recommendation
    assert advice.recommendation.value in {"continue-ga", "gradient-ascent"}
    with pytest.raises(ValueError, match="at least N \\+ 2"):
        TopologyStopper(BOX).recommendation


# ---------------------------------------------------------------------- pycma


def test_pycma_callback_stops_a_noisy_bowl_on_topology():
    cma = pytest.importorskip("cma")
    f = noisy_bowl(4)
    callback = PycmaCallback()
    es = cma.CMAEvolutionStrategy([0.8, 0.7], 0.3, {"termination_callback": callback, "bounds": [[-1, -1], [1, 1]],
                                                   "maxfevals": 3000, "verbose": -9, "seed": 2})
    batches = []
    while not es.stop():
        X = es.ask()
        values = [f(x) for x in X]
        es.tell(X, values)
        batches.append((np.array(X), np.array(values)))
    assert "callback" in es.stop() and "maxfevals" not in es.stop()
    assert es.countevals < 3000
    stopper = callback.stopper
    assert stopper.stop().rules == ["topology-convergence"]
    assert stopper.space is not None and np.allclose(stopper.space.upper, 1.0)  # bounds read from pycma
    assert stopper.n_evaluations == es.countevals == sum(len(v) for _, v in batches)
    # a stopper fed the same iterations by hand decides the same, row for row
    twin = TopologyStopper(BOX, maximize=False)
    for X, values in batches:
        twin.observe_batch(X, values)
        twin.end_generation()
    _assert_same_rows(twin.history, stopper.history)
    _assert_same_rows([twin.stop().reasons[0].figures], [stopper.stop().reasons[0].figures])
    # same advice; the start is the same point (its row differs: pycma feeds each iteration sorted by value)
    assert twin.recommendation.recommendation == stopper.recommendation.recommendation
    assert np.array_equal(twin.recommendation.start_points, stopper.recommendation.start_points)
    # the best value pycma reached lies within a few noise levels of the true minimum 0
    assert stopper.best.value < 10 * NOISE


def test_pycma_elitist_solutions_are_not_fed_twice():
    cma = pytest.importorskip("cma")
    f = noisy_bowl(5)
    callback = PycmaCallback(TopologyStopper(maximize=False))
    es = cma.CMAEvolutionStrategy([0.5, 0.5], 0.3, {"termination_callback": callback, "CMA_elitist": True,
                                                   "maxiter": 8, "verbose": -9, "seed": 3})
    told = []
    while not es.stop():
        X = es.ask()
        told += [np.array(x) for x in X]
        es.tell(X, [f(x) for x in X])
    X_seen, _ = callback.stopper.archive.evaluated_arrays()
    assert len(X_seen) == len(told) == es.countevals
    assert np.allclose(np.sort(X_seen, axis=0), np.sort(np.array(told), axis=0))


def test_pycma_callback_refuses_a_maximising_stopper():
    with pytest.raises(ValueError, match=r"pycma minimises: give a TopologyStopper\(maximize=False\)"):
        PycmaCallback(TopologyStopper())


# ---------------------------------------------------------------------- Optuna


def test_optuna_callback_stops_the_study_before_its_budget():
    optuna = pytest.importorskip("optuna")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    f = noisy_bowl(6)

    def objective(trial):
        return -f([trial.suggest_float("a", -1, 1), trial.suggest_float("b", -1, 1)])  # maximise -bowl

    study = optuna.create_study(direction="maximize", sampler=optuna.samplers.TPESampler(seed=1))
    callback = OptunaCallback(batch_size=10)
    study.optimize(objective, n_trials=600, callbacks=[callback])
    assert len(study.trials) < 600
    assert callback.decision.rules == ["topology-convergence"]
    stopper = callback.stopper
    assert stopper.maximize is True and stopper.space.names == ("a", "b")
    assert stopper.n_evaluations == len(study.trials) and stopper.generation == len(study.trials) // 10
    X, y = stopper.archive.evaluated_arrays()
    assert np.allclose(X, [[t.params["a"], t.params["b"]] for t in study.trials])
    assert np.allclose(y, [t.value for t in study.trials])
    assert stopper.best.value == pytest.approx(study.best_value) or stopper.best.n_evaluations > 1


def test_optuna_direction_is_respected_and_failures_count():
    optuna = pytest.importorskip("optuna")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize", sampler=optuna.samplers.RandomSampler(seed=0))

    def objective(trial):
        x = trial.suggest_float("x", 0.0, 2.0)
        if trial.number == 2:
            raise optuna.TrialPruned()
        return (x - 1.0) ** 2

    with pytest.raises(ValueError, match="minimises: give a TopologyStopper\\(maximize=False\\)"):
        study.optimize(objective, n_trials=1, callbacks=[OptunaCallback(TopologyStopper())])
    callback = OptunaCallback(batch_size=4)
    study.optimize(objective, n_trials=8, callbacks=[callback])  # trial 0 came from the failed call
    stopper = callback.stopper
    assert stopper.maximize is False
    assert stopper.n_evaluations == 9 and stopper.archive.n_failed == 1 and stopper.generation == 2


# ---------------------------------------------------------------------- pymoo


def _pymoo_problem(f):
    from pymoo.core.problem import Problem

    class Bowl(Problem):
        def __init__(self):
            super().__init__(n_var=2, n_obj=1, xl=-1.0, xu=1.0)

        def _evaluate(self, X, out, *args, **kwargs):
            out["F"] = np.array([f(x) for x in X])

    return Bowl()


def test_pymoo_termination_stops_a_ga_before_its_budget():
    pytest.importorskip("pymoo")
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.core.termination import TerminateIfAny
    from pymoo.optimize import minimize
    from pymoo.termination import get_termination

    from tao_opt.adapters.stoppers import PymooTermination

    term = PymooTermination(TopologyStopper(BOX, maximize=False))
    res = minimize(_pymoo_problem(noisy_bowl(7)), GA(pop_size=20), TerminateIfAny(term, get_termination("n_gen", 200)),
                   seed=1, save_history=False)
    assert res.algorithm.n_gen < 200
    assert term.decision.rules == ["topology-convergence"]  # shared with pymoo's deep copy
    stopper = term.stopper
    assert stopper.n_evaluations == res.algorithm.evaluator.n_eval  # each evaluation fed once
    assert stopper.generation == stopper.n_evaluations // 20  # one generation per pymoo generation of 20
    X, y = stopper.archive.evaluated_arrays()
    assert len(np.unique(X, axis=0)) == len(X)  # survivors were not fed again


@pytest.mark.parametrize("algorithm", ["NelderMead", "PatternSearch"])
def test_pymoo_termination_feeds_every_evaluation_of_a_local_search(algorithm):
    """NelderMead and PatternSearch evaluate several times per iteration (algorithm.off holds only the last):
    every evaluation is fed once, none is lost."""
    pytest.importorskip("pymoo")
    import pymoo.algorithms.soo.nonconvex.nelder as nelder
    import pymoo.algorithms.soo.nonconvex.pattern as pattern
    from pymoo.core.problem import Problem
    from pymoo.core.termination import TerminateIfAny
    from pymoo.optimize import minimize
    from pymoo.termination import get_termination

    from tao_opt.adapters.stoppers import PymooTermination

    class Wavy(Problem):
        def __init__(self):
            super().__init__(n_var=2, n_obj=1, xl=-1.0, xu=1.0)
            self.seen = []

        def _evaluate(self, X, out, *args, **kwargs):
            self.seen.extend(map(tuple, X))
            out["F"] = ((X - 0.3) ** 2).sum(axis=1) + 0.1 * np.sin(20 * X[:, 0])

    cls = getattr(nelder, algorithm, None) or getattr(pattern, algorithm)
    problem = Wavy()
    stopper = TopologyStopper(BOX, maximize=False, rule=MaxGenerations(10**6), duplicate_tol=1e-12)  # watch only
    res = minimize(problem, cls(), TerminateIfAny(PymooTermination(stopper), get_termination("n_eval", 200)), seed=1)
    assert stopper.n_evaluations == res.algorithm.evaluator.n_eval == len(problem.seen)
    fed = {tuple(r.x) for r in stopper.archive.records()}
    assert fed == set(problem.seen)


def test_pymoo_termination_reads_bounds_from_the_problem():
    pytest.importorskip("pymoo")
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.optimize import minimize

    from tao_opt.adapters.stoppers import PymooTermination

    term = PymooTermination(batch_size=30)
    res = minimize(_pymoo_problem(noisy_bowl(8)), GA(pop_size=15), term, seed=2)
    stopper = term.stopper
    assert np.allclose(stopper.space.lower, -1.0) and np.allclose(stopper.space.upper, 1.0)
    assert stopper.n_evaluations == res.algorithm.evaluator.n_eval
    assert all(row["n_evaluations"] % 30 == 0 for row in stopper.history)
    with pytest.raises(ValueError, match="pymoo minimises"):
        PymooTermination(TopologyStopper())


def test_archive_instance_can_be_shared():
    archive = Archive()
    stopper = TopologyStopper(BOX, archive=archive)
    stopper.observe([0.1, 0.2], 1.0)
    assert archive.n_evaluated == 1 and archive.records()[0].source == "observed"
