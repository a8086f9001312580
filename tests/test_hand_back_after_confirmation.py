"""A stage whose best and model point trail the GA's incumbent beyond the noise hands the run back to the GA,
which goes on to the budget without verdict stops (design record 0029), and a resumed run does the same.
Points within the noise of each other keep the stop (tests/test_pipeline.py's steady-state run)."""

import numpy as np
import pytest

import tao_opt.stages.gradient as gradient
from tao_opt import Archive, TAOptimizer
from tao_opt.stopping import Stagnation, TopologyConvergence

X_PEAK = np.array([0.4, -0.7])
WEIGHTS = np.array([1.0, 30.0])
BUDGET = 1000
SEED = 55  # a run whose stage and model point trail the GA's incumbent beyond the noise in its confirmation
VERDICTS = {"topology-convergence", "few-maxima-convergence", "boundary-convergence"}


def distance(x):
    """The cone's value above its tip (noise-free), in the metric of its weights."""
    return float(np.sqrt(np.sum(WEIGHTS * (np.asarray(x, dtype=float) - X_PEAK) ** 2)))


def value(c):
    """A sharp minimum (an ill-conditioned cone) whose noise scales with the value, keyed on the record."""
    z = np.random.default_rng([SEED, c.id]).standard_normal()
    return (1.0 + distance(c.x)) * (1.0 + 0.03 * z)


@pytest.fixture
def stage_misses(monkeypatch):
    """The stage as it was before it refined its stencil at a sharp top (design record 0031): on this cone it then
    misses, which is the case the hand-back is for. With the refinement the stage finds the tip on this seed."""
    monkeypatch.setattr(gradient, "REFINEMENTS", 0)


def make(path=None):
    return TAOptimizer([(-2.0, 2.0)] * 2, seed=SEED, maximize=False, max_evaluations=BUDGET, archive=path)


def drive(opt, kill_at=None, path=None):
    told = 0
    while not opt.stop():
        for c in opt.ask():
            opt.tell(c, value(c))
            told += 1
            if told == kill_at:
                opt = make(path)  # abandon this one mid-batch: what a kill leaves behind
                break
    return opt


def test_a_confirmation_the_gas_incumbent_wins_sends_the_run_on_to_the_budget(stage_misses):
    opt = drive(make())
    reasons = opt.stop().reasons
    rules = [r.rule for r in reasons]
    first = rules.index("confirmed")
    assert reasons[first].figures["winner"] == "ga"
    assert rules[first + 1] == "hand-back" and reasons[first + 1].figures["phase"] == "confirm"
    # no verdict ends the run again: the budget does, then the final confirmation
    assert not VERDICTS & set(rules[first + 1 :])
    assert rules[-3:] == ["max-evaluations", "confirmed", "final-answer"]
    assert opt._n_evaluations == BUDGET
    # noise-free, the answer is closer to the tip than the GA's incumbent that the stage could not improve
    # (the first confirmation's first point), which was among the final confirmation's candidates: 0.017
    # against 0.027 on this seed
    incumbent = next(r for r in opt.archive.records() if r.source == "confirm")
    assert distance(reasons[-1].figures["x"]) < 0.8 * distance(incumbent.x)
    final = opt.archive.get_meta("pipeline")["kept"]
    assert np.allclose(final, incumbent.x)
    # the test's own figures: on the confirmation's fresh evaluations, every other point trails beyond 2 se
    trail = reasons[first].figures["trail"]
    assert all(trail[label]["gap_in_se"] > 2.0 for label in ("stage", "model") if label in trail)


def test_a_run_killed_after_the_hand_back_resumes_without_verdict_stops(tmp_path, stage_misses):
    expected = drive(make(tmp_path / "a.sqlite"))
    left = next(r for r in expected.stop().reasons if r.rule == "hand-back").figures["left"]
    path = tmp_path / "b.sqlite"
    again = drive(make(path), kill_at=BUDGET - left + 7, path=path)
    assert again.stop().rules == expected.stop().rules
    with Archive(tmp_path / "a.sqlite") as a, Archive(path) as b:
        assert [(r.id, tuple(r.x), r.value, r.source) for r in a.records()] == [
            (r.id, tuple(r.x), r.value, r.source) for r in b.records()
        ]


def test_after_a_hand_back_a_steady_state_driver_with_candidates_out_reaches_the_end():
    """A limit rule's stop seen while candidates are out drains them; when the drained results lift it and only
    a verdict is left, which a hand-back has switched off, the GA must hand out candidates again (it used to
    wait forever: ask() empty, nothing out, stop() falsy)."""
    rng = np.random.default_rng(1)
    opt = TAOptimizer([(-1, 1)] * 2, population_size=20, seed=1, mode="steady-state", max_evaluations=1500,
                      stop_rules=[TopologyConvergence(basin=False, stall=True), Stagnation(tol=0.0, generations=2)])
    opt._pipe.kept = [0.3, 0.3]  # the state a hand-back leaves, verdicts off (white box: set to reach it directly)
    out, idle = list(opt.ask(30)), 0
    while not opt.stop():
        if out:
            c = out.pop(0)
            opt.tell(c, -float(np.sum((np.asarray(c.x) - 0.3) ** 2)) + 0.01 * rng.standard_normal())
        else:
            idle += 1
            assert idle < 50, "the driver waits forever: nothing out and no new candidate"
        out += opt.ask(30 - len(out))
    assert opt.stop().rules[0] == "stagnation" and "topology-convergence" not in opt.stop().rules


def test_the_hand_back_test_reads_each_points_own_confirmation_evaluations():
    """The confirmation stores its ids per compared point; each group is that point's evaluations, and a state
    written before the ids were stored (no ``by_label``) is read as the same groups. Seed 4's first confirmation
    compares the GA's incumbent, the stage's best and the model's point."""

    def noisy(c):
        return (1.0 + distance(c.x)) * (1.0 + 0.03 * np.random.default_rng([4, c.id]).standard_normal())

    opt = TAOptimizer([(-2.0, 2.0)] * 2, seed=4, maximize=False, max_evaluations=BUDGET)
    pipe = opt._pipe
    while not opt.stop() and not (pipe.confirm and "by_label" in pipe.confirm):
        for c in opt.ask():
            opt.tell(c, noisy(c))
    confirm = pipe.confirm
    assert confirm is not None and confirm["labels"] == ["ga", "stage", "model"]
    for c in opt.ask():  # the confirmation's evaluations
        opt.tell(c, noisy(c))
    assert pipe.confirm is confirm and all(opt.archive.record(i).status == "evaluated" for i in confirm["ids"])
    points = dict(zip(confirm["labels"], confirm["points"]))
    fresh = pipe._fresh_values()
    assert set(fresh) == {"ga", "stage", "model"}
    for label, group in [*confirm["by_label"].items(), ("model", confirm["model_ids"])]:
        assert group and all(np.allclose(opt.archive.record(i).x, points[label]) for i in group)
        assert fresh[label] == [opt.archive.record(i).value for i in group]
    pipe.confirm = {k: v for k, v in confirm.items() if k != "by_label"}
    assert pipe._fresh_values() == fresh
    pipe.confirm = confirm
