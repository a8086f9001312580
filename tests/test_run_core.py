"""The run core's rules on hostile input: values, candidates, batches, all-failed runs, huge asks."""

import datetime
import threading

import numpy as np
import pytest
from deap import tools

import tao_opt
from tao_opt import Archive, SearchSpace, TAOptimizer
from tao_opt.adapters.stoppers import TopologyStopper
from tao_opt.ga.optimizer import STEADY_STATE_MAX_ASK
from tao_opt.runcore import check_settings
from tao_opt.stages import GradientAscent, MultistartGradientAscent
from tao_opt.stopping import MaxGenerations


def bowl(x):
    return float(1.0 - np.sum((np.asarray(x) - 0.2) ** 2))


def within(seconds, func, *args, **kw):
    """Run ``func`` in a thread; fail (instead of hanging) when it takes longer than ``seconds``."""
    out = {}

    def target():
        try:
            out["value"] = func(*args, **kw)
        except BaseException as exc:  # noqa: BLE001 (re-raised below)
            out["error"] = exc

    t = threading.Thread(target=target, daemon=True)
    t.start()
    t.join(seconds)
    assert not t.is_alive(), f"{func.__name__} did not return within {seconds} s"
    if "error" in out:
        raise out["error"]
    return out.get("value")


def test_a_generation_of_failures_does_not_hang_the_next_ask():
    opt = TAOptimizer([(-1, 1)] * 2, population_size=4, seed=1, monitor=None)
    while opt.generation == 0:
        for c in opt.ask():
            opt.tell(c, None)
    batch = within(20, opt.ask)  # used to loop for ever in vary() with an empty parent pool
    assert len(batch) == 4 and all(np.all(np.abs(c.x) <= 1) for c in batch)


def test_maximize_with_an_objective_that_always_raises_ends_with_a_clear_error():
    def broken(x):
        raise RuntimeError("solver not installed")

    with pytest.raises(RuntimeError, match="no evaluation succeeded in 40 attempts.*solver not installed"):
        within(60, tao_opt.maximize, broken, [(-1, 1)] * 2, population_size=10, seed=0, progress=False)


@pytest.mark.parametrize("n", [10**9, 10**30, STEADY_STATE_MAX_ASK + 1])
def test_steady_state_ask_refuses_a_huge_n_and_records_nothing(n):
    opt = TAOptimizer([(-1, 1)] * 2, population_size=4, seed=1, monitor=None, mode="steady-state")
    with pytest.raises(ValueError, match=f"n must be at most {STEADY_STATE_MAX_ASK}.*got {n}"):
        opt.ask(n)
    assert len(opt.archive) == 0
    assert [c.id for c in opt.ask(3)] == [0, 1, 2]


def test_tell_refuses_overflowing_and_non_real_values_naming_the_candidate():
    opt = TAOptimizer([(-1, 1)] * 2, population_size=4, seed=1, monitor=None)
    c, d = opt.ask()[:2]
    with pytest.raises(ValueError, match=f"candidate {c.id}.*too large for a float"):
        opt.tell(c, 10**400)
    for bad in (np.timedelta64(3), np.datetime64("2020-01-01"), datetime.timedelta(1), True, np.bool_(False), "1.0",
                1 + 2j, np.array([1.0, 2.0]), np.array(["1"])):
        with pytest.raises(TypeError, match=f"candidate {c.id}"):
            opt.tell(c, bad)
    assert opt.archive.record(c.id).status == "pending"
    opt.tell(c, np.array([[0.5]]))  # a one-element array is a value
    assert opt.archive.record(c.id).value == 0.5
    opt.tell(d, np.float32(0.25))
    assert opt.archive.record(d.id).value == 0.25


def test_tell_prior_refuses_overflow_and_timedelta_naming_the_index():
    opt = TAOptimizer([(-1, 1)], population_size=4, seed=1, monitor=None)
    with pytest.raises(ValueError, match=r"values\[1\].*too large"):
        opt.tell_prior([[0.1], [0.2]], [1.0, 10**400])
    with pytest.raises(TypeError, match=r"values\[0\]"):
        opt.tell_prior([[0.1]], [np.timedelta64(3)])
    assert len(opt.archive) == 0


def test_the_same_value_rule_in_the_stages_and_a_batch_is_any_iterable():
    rng = np.random.default_rng(0)
    space = SearchSpace.from_bounds([(0, 1)] * 2)
    arch = Archive(space=space)
    X = rng.uniform(0, 1, (30, 2))
    arch.add_evaluated(X, [bowl(x) for x in X])
    stage = GradientAscent([0.5, 0.5], archive=arch, space=space, noise_level=0.001, seed=0)
    cs = stage.ask(3)
    with pytest.raises(ValueError, match=f"candidate {cs[0].id}.*too large"):
        stage.tell(cs[0], 10**400)
    with pytest.raises(TypeError, match=f"candidate {cs[0].id}"):
        stage.tell(cs[0], np.timedelta64(1))
    stage.tell(iter(cs), (bowl(c.x) for c in cs))  # generators on both sides
    assert all(arch.record(c.id).status == "evaluated" for c in cs)


def test_multistart_takes_plain_bounds_and_has_one_total_budget():
    rng = np.random.default_rng(1)
    arch = Archive()
    X = rng.uniform(0, 1, (40, 2))
    arch.add_evaluated(X, [bowl(x) for x in X])
    stage = MultistartGradientAscent([[0.3, 0.3], [0.7, 0.7], [0.5, 0.1]], archive=arch, space=[(0, 1), (0, 1)],
                                     noise_level=0.001, seed=0, max_evaluations=25)
    while not stage.stop():
        batch = stage.ask()
        assert batch, "the stage waits for nothing and does not stop"
        stage.tell(batch, [bowl(c.x) for c in batch])
    assert stage.n_evaluations <= 25
    assert len(arch.records(source="multistart-gradient-ascent")) == stage.n_evaluations


def test_a_deap_operator_that_returns_new_individuals_is_used():
    def new_children(a, b):  # returns new lists, leaves its arguments alone
        return [0.5 * (x + y) for x, y in zip(a, b)], [0.5 * (x + y) for x, y in zip(a, b)]

    def to_corner(ind):
        return ([0.9] * len(ind),)

    opt = TAOptimizer([(-1, 1)] * 2, population_size=6, seed=2, monitor=None, mate=new_children, mutate=to_corner,
                      stop_rules=[MaxGenerations(2)], crossover_prob=1.0)
    for _ in range(2):
        batch = opt.ask()
        opt.tell(batch, [bowl(c.x) for c in batch])
    children = [r.x for r in opt.archive.records(source="ga") if r.generation == 1]
    assert len(children) == 6
    # every child is what mutate returned (then made unique by the copy check's own mutation)
    assert sum(np.allclose(x, 0.9) for x in children) >= 1
    assert all(np.all(np.abs(x) <= 1) for x in children)


def test_a_deap_operator_in_place_still_works():
    opt = TAOptimizer([(-1, 1)] * 2, population_size=6, seed=2, monitor=None, stop_rules=[MaxGenerations(2)],
                      mutate=lambda ind: tools.mutGaussian(ind, 0.0, 0.1, 1.0))
    for _ in range(2):
        batch = opt.ask()
        opt.tell(batch, [bowl(c.x) for c in batch])
    assert opt.generation == 2


def test_next_stage_returns_none_on_continue_ga():
    opt = TAOptimizer([(-1, 1)] * 2, population_size=10, seed=1, stop_rules=[MaxGenerations(1)], follow_up=False)
    batch = opt.ask()
    opt.tell(batch, [bowl(c.x) for c in batch])
    assert opt.recommendation.recommendation.value == "continue-ga"  # 10 points: too sparse for a verdict
    assert opt.next_stage() is None


def test_minimising_speaks_of_a_minimum():
    result = tao_opt.minimize(lambda x: -bowl(x), [(-1, 1)] * 2, seed=1, progress=False, max_evaluations=400)
    final = result.stop_reasons[-1]
    assert final.rule == "final-answer" and "minimum" in final.message and "maximum" not in final.message
    assert result.fun == pytest.approx(-1.0, abs=1e-3)


def test_diagnostics_rows_are_typed_and_round_trip_with_unknown_keys():
    from tao_opt.diagnostics import GenerationDiagnostics

    stored = {"generation": 2, "n_points": 40, "noise_level": 0.01, "noise_local": 0.004, "future_field": [1, 2]}
    row = GenerationDiagnostics.from_dict(stored)
    assert row.generation == 2 and row.noise_level == 0.01 and row.depth is None
    assert row.noise_local == 0.004 and dict(row.extra) == {"future_field": [1, 2]}  # a typed field now
    assert row.to_dict() == stored and row == stored and row.get("noise_local") == 0.004
    with pytest.raises(TypeError):
        GenerationDiagnostics.from_dict([("generation", 1)])
    opt = TAOptimizer([(-1, 1)] * 2, population_size=10, seed=1, stop_rules=[MaxGenerations(2)], follow_up=False)
    while not opt.stop():
        batch = opt.ask()
        opt.tell(batch, [bowl(c.x) for c in batch])
    assert all(isinstance(r, GenerationDiagnostics) for r in opt.history)
    assert [r.generation for r in opt.history] == [0, 1] and opt.history[1].n_points == 20
    assert [dict(r) for r in opt.history] == [
        {k: v for k, v in r.items()} for r in opt.archive.history()]  # stored as JSON, as before


def _settings_error(make):
    with pytest.raises(ValueError) as info:
        make()
    return str(info.value)


def test_one_settings_check_on_resume_for_the_ga_and_the_stopper(tmp_path):
    ga_path, stopper_path = tmp_path / "ga.sqlite", tmp_path / "stopper.sqlite"
    box = [(-1.0, 1.0), (-1.0, 1.0)]
    ga = TAOptimizer(box, population_size=6, seed=2, monitor=None, archive=ga_path)
    for c in ga.ask():
        ga.tell(c, bowl(c.x))
    ga.archive.close()
    stopper = TopologyStopper(box, batch_size=5, archive=stopper_path)
    stopper.observe_batch(np.full((7, 2), 0.25), [0.5] * 7)
    stopper.archive.close()

    # unchanged settings: both resume where they were
    again = TAOptimizer(box, population_size=6, seed=2, monitor=None, archive=ga_path)
    assert again.generation == 1 and again.n_evaluations == 6
    again.archive.close()
    resumed = TopologyStopper(box, batch_size=5, archive=stopper_path)
    assert resumed.generation == 1 and resumed.n_evaluations == 7
    resumed.archive.close()

    # a changed setting: the same sentence, naming the setting and both values
    ga_msg = _settings_error(lambda: TAOptimizer(box, maximize=False, population_size=6, monitor=None, archive=ga_path))
    stopper_msg = _settings_error(lambda: TopologyStopper(box, maximize=False, archive=stopper_path))
    expected = (
        "maximize=False differs from the value stored in the archive being resumed (maximize: stored True, given False)"
    )
    assert ga_msg == expected and stopper_msg == expected
    seed_msg = _settings_error(lambda: TAOptimizer(box, population_size=6, seed=5, monitor=None, archive=ga_path))
    assert seed_msg == "seed=5 differs from the value stored in the archive being resumed (seed: stored 2, given 5)"


def test_check_settings_names_every_differing_setting_and_reads_defaults_for_old_archives():
    check_settings({"a": 1, "b": "x"}, {"a": 1})  # unchanged (keys only stored are not compared)
    check_settings({"a": 1}, {"a": 1, "profile": "default"}, defaults={"profile": "default"})
    with pytest.raises(ValueError) as info:
        check_settings({"a": 1}, {"a": 2, "profile": "paper"}, defaults={"profile": "default"})
    assert str(info.value) == (
        "a=2 differs from the value stored in the archive being resumed (a: stored 1, given 2); "
        "profile='paper' differs from the value stored in the archive being resumed "
        "(profile: stored 'default', given 'paper')"
    )
