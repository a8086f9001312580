"""The noise-free test for one basin: quasi-Newton ascents from two distant elite points (design record 0041)."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from helpers.stages import drive

import tao_opt
from tao_opt.archive import Archive
from tao_opt.pipeline import AGREEMENT_KIND, AGREEMENT_PER_SEARCH
from tao_opt.space import SearchSpace
from tao_opt.stages.agreement import AGREE_RULE, QuasiNewtonAgreement
from tao_opt.stages.gradient import HAND_BACK
from tao_opt.stopping import MaxEvaluations, OneBasinTest, default_stop_rules


def rosenbrock(x):
    x = np.asarray(x, dtype=float)
    return float(1.0 + np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))


def two_peaks(x):
    """Two smooth maxima: 1.0 at (-0.5, 0) and 0.6 at (0.5, 0)."""
    x = np.asarray(x, dtype=float)
    return float(np.exp(-20 * np.sum((x - [-0.5, 0]) ** 2)) + 0.6 * np.exp(-20 * np.sum((x - [0.5, 0]) ** 2)))


def twins(x):
    """Two maxima of equal height 0 at (-1, 0) and (1, 0), a symmetric landscape's."""
    x = np.asarray(x, dtype=float)
    return float(-((x[0] ** 2 - 1.0) ** 2) - x[1] ** 2)


def rough(x):
    h = int.from_bytes(hashlib.sha256(np.asarray(x, dtype=float).tobytes()).digest()[:8], "little") / 2.0**64
    return float(np.sum((np.asarray(x) - 0.2) ** 2) + 0.05 * h)


def stage_on(f, starts, *, maximize, budget=600, bounds=((-2, 2), (-2, 2))):
    space = SearchSpace.from_bounds(list(bounds))
    arch = Archive(space=space)
    starts = np.asarray(starts, dtype=float)
    arch.add_evaluated(starts, [f(x) for x in starts])
    st = QuasiNewtonAgreement(starts, archive=arch, space=space, maximize=maximize, noise_level=1e-9,
                              max_evaluations=budget)  # fmt: skip
    drive(st, f)
    return st, arch


def valley_run(path, *, mode="generational", cut=None):
    """The noise-free valley run of the resume tests on an SQLite archive: its records, or None when cut after
    ``cut`` tells (counted over the whole run, resumed or not)."""
    opt = tao_opt.TAOptimizer([(-5, 5)] * 2, seed=2, maximize=False, archive=str(path), max_evaluations=750,
                              mode=mode)  # fmt: skip
    told = opt.n_evaluations
    while not opt.stop():
        cs = opt.ask(1 if mode == "steady-state" else None)
        if not cs:
            break
        for c in cs:
            opt.tell(c, rosenbrock(np.asarray(c.x) / 2.0))
            told += 1
            if cut is not None and told >= cut:
                opt.archive.close()
                return None
    rows = [(r.id, tuple(r.x), r.status, r.value, r.source) for r in opt.archive.records()]
    opt.archive.close()
    return rows


def test_two_ascents_along_a_curved_valley_reach_one_point_the_verdict():
    # starts 1.1 apart on the valley's floor (loss 0.23 and 0.81): both ascents reach the minimum 1.0 to 1e-8
    st, arch = stage_on(rosenbrock, [[0.5, 0.26], [-0.7, 0.5]], maximize=False)
    (reason,) = st.stop().reasons
    assert reason.rule == AGREE_RULE
    f = reason.figures
    assert f["spread"] <= f["allowed"] == pytest.approx(1e-8) and f["end_distance"] <= 1e-3
    assert f["start_distance"] == pytest.approx(np.hypot(1.2, 0.24) / (4 * np.sqrt(2)))
    assert st.best.value - 1.0 < 1e-8 and len(st.searches) == 2
    assert st.n_evaluations <= 600 and {r.source for r in arch.records()[2:]} == {AGREEMENT_KIND}
    assert "converged to one value" in reason.message and not st.pending and st.ask() == []


def test_ascents_that_end_on_two_peaks_hand_back_with_the_higher_one_as_best():
    st, _ = stage_on(two_peaks, [[-0.45, 0.05], [0.55, -0.05]], maximize=True)
    (reason,) = st.stop().reasons
    assert reason.rule == HAND_BACK and "several maxima" in reason.message and reason.figures["ends_apart"]
    assert reason.figures["spread"] == pytest.approx(0.4, abs=1e-6)
    assert st.best.value == pytest.approx(1.0, abs=1e-6) and np.allclose(st.best.x, [-0.5, 0.0], atol=1e-4)


def test_two_maxima_of_equal_height_are_not_one():
    # the values agree to 1e-12, the points lie 2 apart: a symmetric landscape's twins hand back
    st, _ = stage_on(twins, [[-0.8, 0.3], [0.9, -0.2]], maximize=True)
    (reason,) = st.stop().reasons
    assert reason.rule == HAND_BACK and reason.figures["spread"] <= reason.figures["allowed"]
    assert reason.figures["end_distance"] == pytest.approx(2 / (4 * np.sqrt(2)), rel=1e-3)


def test_a_rough_objective_hands_back_at_the_first_ascent_without_loss():
    st, arch = stage_on(rough, [[0.5, 0.5], [-1.0, 1.0]], maximize=False)
    (reason,) = st.stop().reasons
    assert reason.rule == HAND_BACK and reason.figures["ascent"] == 0 and len(st.searches) == 1
    assert st.best.value <= rough([0.5, 0.5]) and st.n_evaluations < 50


def test_a_budget_that_ends_while_an_ascent_still_climbs_hands_back():
    st, _ = stage_on(rosenbrock, [[-1.5, 2.0], [1.5, -1.5]], maximize=False, budget=2 * 7)
    assert list(st.stop().rules) == [HAND_BACK] and st.n_evaluations <= 14


@pytest.mark.parametrize(
    "kw, word",
    [
        ({"starts": [[0.0, 0.0]]}, "starts"),
        ({"max_evaluations": 13}, "max_evaluations"),
        ({"noise_level": -1.0}, "noise_level"),
        ({"noise_level": float("nan")}, "noise_level"),
        ({"starts": [[0.0, 0.0], [3.0, 0.0]]}, "start"),
    ],
)
def test_rejects_bad_arguments(kw, word):
    space = SearchSpace.from_bounds([(-2, 2)] * 2)
    args = {"starts": [[0.0, 0.0], [1.0, 1.0]], "max_evaluations": 100, "noise_level": 1e-9, **kw}
    with pytest.raises(ValueError, match=word):
        QuasiNewtonAgreement(args.pop("starts"), archive=Archive(space=space), space=space, **args)


def test_a_noise_free_valley_stops_on_the_agreement_far_below_the_ga_at_the_budget():
    # the curved valley has no quadratic basin and many maxima of the data's graph: no other verdict comes; at
    # half of B the two ascents reach the minimum, the run ends there, 1e6 times below the GA run to B
    def rb(x):
        return rosenbrock(np.asarray(x) / 2.0)

    b = 750
    ended = 0
    for seed in (1, 2, 3):
        plain = tao_opt.minimize(rb, [(-5, 5)] * 2, max_evaluations=b, seed=seed, progress=False, follow_up=False)
        r = tao_opt.minimize(rb, [(-5, 5)] * 2, max_evaluations=b, seed=seed, progress=False)
        rules = [s.rule for s in r.stop_reasons]
        test = next(s for s in r.stop_reasons if s.rule == "agreement-test")
        assert test.figures["phase"] == "ga" and test.figures["start_distance"] >= 0.1
        first = r.archive.records(source=AGREEMENT_KIND)[0].id
        assert OneBasinTest().share * b <= first <= OneBasinTest().share * b + 60  # the generation that reaches it
        assert len(r.archive.records(source=AGREEMENT_KIND)) <= 2 * AGREEMENT_PER_SEARCH * b
        assert r.fun - 1.0 < 1e-7 and r.fun - 1.0 < 1e-3 * (plain.fun - 1.0) and r.nfev <= b
        if AGREE_RULE in rules:
            ended += 1
            assert r.nfev < b and r.success
    assert ended >= 2


def test_the_test_runs_once_and_never_on_a_noisy_objective():
    rng = np.random.default_rng(0)
    noisy = tao_opt.minimize(lambda x: rosenbrock(np.asarray(x) / 2.0) + 0.01 * rng.standard_normal(),
                             [(-5, 5)] * 2, max_evaluations=600, seed=1, progress=False)  # fmt: skip
    assert not noisy.archive.records(source=AGREEMENT_KIND)
    # two smooth peaks in a noise-free run: the ascents end apart, the GA goes on to the budget, no second test
    r = tao_opt.maximize(lambda x: two_peaks(np.asarray(x) / 2.0), [(-3, 3)] * 2, max_evaluations=600, seed=3,
                         progress=False)  # fmt: skip
    rules = [s.rule for s in r.stop_reasons]
    assert rules.count("agreement-test") <= 1 and AGREE_RULE not in rules
    assert r.fun == pytest.approx(1.0, abs=1e-6)
    if "agreement-test" in rules:  # the ascents ended on the two peaks: verdicts off, the polish starts outside
        assert r.optimizer._pipe.apart and r.optimizer._pipe.verdicts_off


def test_no_test_without_a_budget_or_follow_up():
    def rb(x):
        return rosenbrock(np.asarray(x) / 2.0)

    opt = tao_opt.TAOptimizer([(-5, 5)] * 2, seed=1, maximize=False, stop_rules=[MaxEvaluations(400)])
    while not opt.stop():
        cs = opt.ask()
        if not cs:
            break
        opt.tell(cs, [rb(c.x) for c in cs])
    assert not opt.archive.records(source=AGREEMENT_KIND)
    r = tao_opt.minimize(rb, [(-5, 5)] * 2, max_evaluations=400, seed=1, progress=False, follow_up=False)
    assert not r.archive.records(source=AGREEMENT_KIND)


def test_a_run_interrupted_during_the_test_resumes_to_the_same_archive(tmp_path):
    reference = valley_run(tmp_path / "ref.sqlite")
    test = [row[0] for row in reference if row[4] == AGREEMENT_KIND]
    assert test
    for cut in (test[0] + 1, test[0] + 5, test[0] + 40):  # in the first ascent's stencil, later in the stage
        path = tmp_path / f"cut{cut}.sqlite"
        assert valley_run(path, cut=cut) is None
        assert valley_run(path) == reference


def test_the_rule_asks_only_noise_free_runs_with_a_budget_and_checks_its_share():
    class View:
        def __init__(self, rows, spent, budget):
            self.history, self.n_evaluations, self.max_evaluations = rows, spent, budget

    exact = {"deterministic": True, "noise_level": 1e-9}
    rule = OneBasinTest()
    assert rule.check(View([exact], 500, 1000)).figures["share"] == 0.5
    assert rule.check(View([exact], 499, 1000)) is None
    assert rule.check(View([exact], 900, None)) is None  # no run budget (a MaxEvaluations rule alone)
    assert rule.check(View([{"deterministic": False, "noise_level": 0.1}], 900, 1000)) is None
    assert rule.check(View([{"deterministic": True, "noise_level": 0.0}], 900, 1000)) is None
    assert rule.check(View([], 900, 1000)) is None
    assert any(isinstance(r, OneBasinTest) for r in default_stop_rules())
    for bad in (0, 1, 1.5, -0.1, float("nan"), True, "0.5"):
        with pytest.raises(ValueError, match="share"):
            OneBasinTest(share=bad)


def test_rules_without_the_test_run_to_the_budget_as_before():
    def rb(x):
        return rosenbrock(np.asarray(x) / 2.0)

    rules = [r for r in default_stop_rules() if not isinstance(r, OneBasinTest)]
    r = tao_opt.minimize(rb, [(-5, 5)] * 2, max_evaluations=750, seed=1, progress=False, stop_rules=rules)
    assert not r.archive.records(source=AGREEMENT_KIND) and r.nfev == 750


def test_ascents_that_end_on_the_box_hand_back_for_the_boundary_verdicts():
    # the minimum lies beyond the right face: both ascents end on it, at one point, and still hand back
    def f(x):
        return float(np.sum((np.asarray(x) - [3.0, 0.0]) ** 2))

    st, _ = stage_on(f, [[0.5, 1.0], [-1.0, -1.0]], maximize=False)
    (reason,) = st.stop().reasons
    assert reason.rule == HAND_BACK and "face" in reason.message and st.best.x[0] == pytest.approx(2.0)


def test_after_ascents_that_end_apart_the_polish_starts_from_the_best_point_outside_them():
    # the ascents' converged ends (0.9 and 0.5, exact maxima) outrank a GA point of the higher basin (0.8, not
    # climbed yet): the polish starts there, or it would stay at a maximum already known (0041)
    opt = tao_opt.TAOptimizer([(-1, 1)] * 2, seed=0, max_evaluations=400)
    arch = opt.archive
    arch.add_evaluated([[0.5, 0.5], [-0.5, 0.2]], [0.8, 0.3], source="ga")
    arch.add_evaluated([[0.1, -0.6], [0.9, -0.9]], [0.9, 0.5], source=AGREEMENT_KIND)
    pipe = opt._pipe
    assert np.allclose(pipe._polish_start().x, [0.1, -0.6])  # before the test ends apart: the best point
    pipe.apart = True
    start = pipe._polish_start()
    assert np.allclose(start.x, [0.5, 0.5]) and start.value == 0.8
    pipe.apart = False
    assert pipe.to_json()["apart"] is False and "agreement_tried" in pipe.to_json()


def test_after_the_test_hands_back_the_resolution_rule_no_longer_ends_the_run():
    # the elite of the data after a hand-back is the ascents' stencil around their end, within the tolerance of
    # it by construction: resolution-reached would end the run there, with the GA's best basin unpolished
    from tao_opt.stopping.base import StopDecision, StopReason

    opt = tao_opt.TAOptimizer([(-1, 1)] * 2, seed=0, max_evaluations=400)
    pipe = opt._pipe
    pipe.kept = [0.0, 0.0]  # verdicts off, as the test's hand-back sets them
    opt._ga_idle = lambda: True
    opt._ga_decision = lambda: StopDecision((StopReason("resolution-reached", "converged", {}),))
    pipe._advance_ga()
    assert pipe.phase == "ga" and pipe.hold == opt.generation and not pipe.reasons
    pipe.kept, pipe.hold = None, -1  # verdicts on: the same decision ends the run
    pipe._advance_ga()
    assert pipe.phase == "done" and [r.rule for r in pipe.reasons][0] == "resolution-reached"


def test_an_ascent_that_takes_no_step_ends_the_test_without_a_second_one():
    # a kink at the first start (every stencil point worse, as at a rough objective's spike): no test, the
    # second ascent is not run
    def kink(x):
        return float(np.sum(np.abs(np.asarray(x) - [0.3, -0.2])))

    st, arch = stage_on(kink, [[0.3, -0.2], [-1.0, 1.0]], maximize=False)
    (reason,) = st.stop().reasons
    assert reason.rule == HAND_BACK and "took no step" in reason.message and len(st.searches) == 1
    assert st.best.value == 0.0 and st.n_evaluations < 40


def test_steady_state_with_evaluations_in_flight_goes_on_after_the_test():
    # four evaluations out at a time, the oldest finishing first: the test waited for the GA's candidates still
    # out, and its hand-back used to leave the GA waiting forever (the run neither asked nor stopped)
    def rb(x):
        return rosenbrock(np.asarray(x) / 2.0)

    for seed in (1, 3):
        opt = tao_opt.TAOptimizer([(-5, 5)] * 2, seed=seed, maximize=False, max_evaluations=750, mode="steady-state")
        out, idle = [], 0
        while not opt.stop() and idle < 50:
            out += opt.ask(4 - len(out)) if len(out) < 4 else []
            if not out:
                idle += 1
                continue
            c = out.pop(0)
            opt.tell(c, rb(c.x))
        assert opt.stop() and opt.n_evaluations <= 750
        assert "agreement-test" in opt.stop().rules and opt.best.value - 1.0 < 1e-6


def test_a_steady_state_run_resumed_after_the_test_rebuilds_the_population_from_the_ga_alone(tmp_path):
    # the live population holds only the GA's records; rebuilt from every record, it was the ascents' stencil
    reference = valley_run(tmp_path / "ref.sqlite", mode="steady-state")
    test = [row[0] for row in reference if row[4] == AGREEMENT_KIND]
    assert test and test[-1] < len(reference) - 50  # the GA went on after the test
    for cut in (test[0] + 5, test[-1] + 20):
        path = tmp_path / f"cut{cut}.sqlite"
        assert valley_run(path, mode="steady-state", cut=cut) is None
        assert valley_run(path, mode="steady-state") == reference


def test_only_the_better_end_on_the_face_makes_a_boundary_case():
    # the better ascent ends at an interior peak, the other on the face: ends apart, not a boundary optimum
    def f(x):
        x = np.asarray(x, dtype=float)
        return float(np.exp(-4 * np.sum((x - [-1.0, 0.0]) ** 2)) + 0.5 * np.exp(-2 * (x[0] - 2.0) ** 2 - 4 * x[1] ** 2))

    st, _ = stage_on(f, [[-0.9, 0.1], [1.4, 0.2]], maximize=True)
    (reason,) = st.stop().reasons
    assert reason.rule == HAND_BACK and reason.figures["ends_apart"] and not reason.figures.get("on_face")
    assert st.best.value == pytest.approx(1.0, abs=1e-6)


def test_stage_candidates_asked_before_a_resume_and_told_after_it_are_not_handed_out_again(tmp_path):
    """Found by fuzzing: a resumed stage handed its candidates of before the resume out again although they had
    been told directly (as the guide allows), and telling them again raised "already told"; ``pending`` did
    not list them after the resume."""
    path = tmp_path / "run.sqlite"
    kw = dict(max_evaluations=600, seed=1, population_size=20, archive=path, maximize=False)
    opt = tao_opt.TAOptimizer([(-2, 2), (-2, 2)], **kw)
    for _ in range(600):  # bounded: the test is due at 300 evaluations
        if opt.stage is not None and opt.stage.name == AGREEMENT_KIND and opt.stage.n_evaluations >= 10:
            break
        assert not opt.stop(), "the run ended before the test for one basin"
        for c in opt.ask():
            opt.tell(c, rosenbrock(c.x))
    asked = [c.id for c in opt.ask()]
    assert asked
    opt.archive.close()
    del opt

    opt = tao_opt.TAOptimizer([(-2, 2), (-2, 2)], **kw)
    assert [c.id for c in opt.pending] == asked
    for i in asked:
        opt.tell(i, rosenbrock(opt.archive.record(i).x))
    assert opt.pending == []
    again = opt.ask()
    assert again and not {c.id for c in again} & set(asked)
    for c in again:
        opt.tell(c, rosenbrock(c.x))
    for _ in range(600):  # the run goes on to its end
        if opt.stop():
            break
        for c in opt.ask():
            opt.tell(c, rosenbrock(c.x))
    assert opt.stop() and opt.n_evaluations <= 600


def test_a_duplicate_tolerance_too_wide_for_the_ascents_skips_the_test_instead_of_raising():
    """Found by fuzzing: with duplicate_tol = 0.15 the ascents' shortest step (10 tolerances) exceeds the box's
    diagonal; building the test raised "step must be ..." from stop(), naming an argument nobody gave."""
    result = tao_opt.minimize(rosenbrock, [(-2, 2), (-2, 2)], max_evaluations=400, seed=1, population_size=20,
                              duplicate_tol=0.15)
    assert result.nfev <= 400
    assert not any(r.rule == AGREE_RULE for r in result.stop_reasons)
