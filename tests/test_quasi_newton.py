"""The quasi-Newton ascent for noise-free objectives, and the pipeline's polish of a noise-free run (0032)."""

from __future__ import annotations

import hashlib
import inspect
import sys
import warnings

import numpy as np
import pytest
from helpers.rules import without_one_basin_test
from helpers.stages import drive

import tao_opt
from tao_opt.archive import Archive
from tao_opt.pipeline import POLISH_KIND, POLISH_PER_DIM
from tao_opt.space import SearchSpace
from tao_opt.stages import QuasiNewton
from tao_opt.stages.gradient import HAND_BACK




def rosenbrock(x):
    x = np.asarray(x, dtype=float)
    return float(1.0 + np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))


def rough(x):
    """A deterministic objective rough at every scale: a bowl plus a hash of the point (frozen noise)."""
    h = int.from_bytes(hashlib.sha256(np.asarray(x, dtype=float).tobytes()).digest()[:8], "little") / 2.0**64
    return float(np.sum((np.asarray(x) - 0.2) ** 2) + 0.05 * h)


def archive_with(space, f, points):
    arch = Archive(space=space)
    arch.add_evaluated(points, [f(x) for x in points])
    return arch


def test_climbs_a_curved_valley_to_the_tolerance_and_never_loses():
    # the Rosenbrock valley from a point a GA would end at (loss 1.2e-2): BFGS on forward differences reaches
    # 1e-7 within 25 (N + 1) = 75 evaluations (it stops when two steps gain at most the tolerance 1e-9); the
    # noisy gradient stage's stencil (h >= 1e-3) cannot
    space = SearchSpace.from_bounds([(-2, 2)] * 2)
    start = np.array([0.9, 0.82])
    rng = np.random.default_rng(0)
    arch = archive_with(space, rosenbrock, np.clip(start + 0.05 * rng.standard_normal((20, 2)), -2, 2))
    n0 = len(arch)
    st = QuasiNewton(start, archive=arch, space=space, maximize=False, noise_level=1e-9)
    drive(st, rosenbrock)
    assert rosenbrock(start) - 1.0 > 1e-2
    assert st.best.value - 1.0 < 1e-7 and st.best.value <= rosenbrock(start)
    assert st.stop().rules[0] in ("improvement-below-tolerance", "step-below-resolution")
    assert st.n_evaluations <= 75 and len(arch) == n0 + st.n_evaluations
    assert {r.source for r in arch.records()[n0:]} == {"quasi-newton"}
    # the first batch evaluates the start again beside its N stencil points
    assert np.allclose(arch.records()[n0].x, start)


def test_results_told_in_any_order_give_the_same_ascent():
    # the stencil's values are matched to its points by record id, not by the order of the tells
    space = SearchSpace.from_bounds([(-2, 2)] * 3)
    start = np.array([0.5, 0.4, 0.3])
    ends = []
    for reverse in (False, True):
        arch = archive_with(space, rosenbrock, np.array([[0.0, 0.0, 0.0], [1.5, 1.5, 1.5], [start[0], 0.0, 1.0]]))
        st = QuasiNewton(start, archive=arch, space=space, maximize=False, noise_level=1e-9, max_evaluations=60)
        while not st.stop():
            cs = st.ask()
            if not cs:
                break
            for c in reversed(cs) if reverse else cs:
                st.tell(c, rosenbrock(c.x))
        ends.append((st.best.value, st.n_accepted))
    assert ends[0] == ends[1] and ends[0][1] > 3


def test_a_budget_that_ends_while_gaining_hands_back_unless_it_is_a_final_polish():
    space = SearchSpace.from_bounds([(-2, 2)] * 2)
    start = np.array([-1.2, 1.0])  # the classic start: a long way round the valley
    for hand_back, rule in ((True, HAND_BACK), (False, "max-evaluations")):
        arch = archive_with(space, rosenbrock, np.array([[0.0, 0.0], [1.5, 1.5], [-1.0, 1.0]]))
        st = QuasiNewton(start, archive=arch, space=space, maximize=False, noise_level=1e-9, max_evaluations=30,
                         hand_back=hand_back)  # fmt: skip
        drive(st, rosenbrock)
        assert st.stop().rules == [rule] and st.n_evaluations == 30
        assert st.best.value < rosenbrock(start)


def test_a_rough_objective_hands_back_without_loss():
    # frozen noise: the forward differences are the hash's, and predict about 1e5 times what a step along them
    # gains (or no step gains at all); the stage gives the run back after its first line search, its best still
    # the start, for every start
    space = SearchSpace.from_bounds([(-1, 1)] * 3)
    rng = np.random.default_rng(1)
    for start in rng.uniform(-0.5, 0.5, (10, 3)):
        arch = archive_with(space, rough, rng.uniform(-1, 1, (30, 3)))
        st = QuasiNewton(start, archive=arch, space=space, maximize=False, noise_level=1e-9)
        drive(st, rough)
        assert st.stop().rules == [HAND_BACK] and st.n_accepted == 0
        assert "rough at the stencil's scale" in st.stop().reasons[0].message or "not in a smooth basin" in (
            st.stop().reasons[0].message
        )
        first = arch.records(source="quasi-newton")[0]  # the start, evaluated again (a hash of its bytes)
        assert np.allclose(first.x, start) and st.best.value == first.value and st.n_evaluations <= 3 + 1 + 3 * 10


def test_stays_in_the_box_and_ends_on_the_face_the_optimum_lies_beyond():
    space = SearchSpace.from_bounds([(0, 1)] * 2)
    f = lambda x: float((x[0] - 1.5) ** 2 + (x[1] - 0.4) ** 2)  # noqa: E731
    arch = archive_with(space, f, np.array([[0.5, 0.5], [0.6, 0.2], [0.7, 0.7]]))
    st = QuasiNewton([0.6, 0.5], archive=arch, space=space, maximize=False, noise_level=1e-12)
    drive(st, f)
    asked = np.array([r.x for r in arch.records(source="quasi-newton")])
    assert np.all((asked >= 0) & (asked <= 1))
    assert st.best.x[0] == 1.0 and abs(st.best.x[1] - 0.4) < 1e-6


def test_maximises_and_reports_its_figures():
    # an ellipsoid of condition 1000: the BFGS model learns the curvatures (its inverse Hessian's eigenvalues
    # match the true ones within 10 %) and converges within 200 evaluations (155 here)
    space = SearchSpace.from_bounds([(-3, 3)] * 4)
    A = np.diag([1.0, 10.0, 100.0, 1000.0])
    f = lambda x: float(5.0 - (np.asarray(x) - 0.7) @ A @ (np.asarray(x) - 0.7))  # noqa: E731
    arch = archive_with(space, f, np.random.default_rng(3).uniform(-3, 3, (40, 4)))
    st = QuasiNewton(np.zeros(4), archive=arch, space=space, maximize=True, noise_level=5e-9, max_evaluations=200)
    drive(st, f)
    assert 5.0 - st.best.value < 1e-8 and st.n_evaluations < 200
    true = np.sort(1.0 / (2.0 * 36.0 * np.diag(A)))  # the inverse of minus the Hessian in normalised units (width 6)
    assert np.allclose(np.sort(np.linalg.eigvalsh(st.inverse)), true, rtol=0.1)
    reason = st.stop().reasons[0]
    assert reason.figures["steps_accepted"] == st.n_accepted > 0 and reason.figures["tolerance"] == 5e-9


@pytest.mark.parametrize(
    "kw, word",
    [({"max_evaluations": 0}, "max_evaluations"), ({"step": -1.0}, "step"), ({"hand_back": "yes"}, "hand_back"),
     ({"noise_level": -1.0}, "noise_level"), ({"noise_level": float("nan")}, "noise_level"),
     ({"step": 1e300}, "step must be a finite number >= 1e-08 and <= 1.41421"), ({"step": 1e-300}, "step"),
     ({"seed": "banana"}, "seed"), ({"seed": -1}, "seed"), ({"source": ""}, "source"), ({"source": None}, "source")],
)  # fmt: skip
def test_rejects_bad_arguments(kw, word):
    space = SearchSpace.from_bounds([(0, 1)] * 2)
    arch = archive_with(space, rosenbrock, np.array([[0.5, 0.5]]))
    with pytest.raises(ValueError, match=word):
        QuasiNewton([0.5, 0.5], archive=arch, space=space, **kw)
    with pytest.raises(ValueError, match="start"):
        QuasiNewton([1.5, 0.5], archive=arch, space=space)


def test_a_noise_free_run_the_budget_ends_is_polished_and_what_is_left_goes_back_to_the_ga():
    # no topology verdict on the valley within B = 750 (its curved floor holds many maxima of the data's graph):
    # the GA keeps B / 10 = 75 evaluations, the quasi-Newton ascent from its best point spends what it needs,
    # and the rest goes back to the GA; the answer is the best value of all, far below the GA's
    def rb(x):
        return rosenbrock(np.asarray(x) / 2.0)

    # (without the test for one basin of 0041, which ends this run at 489 evaluations with the same answer)
    plain = tao_opt.minimize(rb, [(-5, 5)] * 2, max_evaluations=750, seed=4, progress=False, follow_up=False)
    with warnings.catch_warnings():  # the analyses of data with the polish's stencils in it warn of nothing
        warnings.simplefilter("error", RuntimeWarning)
        r = tao_opt.minimize(rb, [(-5, 5)] * 2, max_evaluations=750, seed=4, progress=False,
                             stop_rules=without_one_basin_test())
    rules = [s.rule for s in r.stop_reasons]
    assert r.nfev == 750 and rules[0] == "max-evaluations" and rules[-1] == "final-answer"
    assert "675 evaluations" in r.stop_reasons[0].message and "75 kept for the quadratic model's points, then" in (
        r.stop_reasons[0].message
    )
    # at most 4 (N + 1) = 12 model steps (0023), then the polish with the rest
    steps = r.stop_reasons[1]
    assert steps.rule == "model-steps" and steps.figures["n_points"] <= 12 and "quasi-Newton ascent" in steps.message
    polish = r.archive.records(source=POLISH_KIND)
    assert len(polish) > 0 and len(polish) + steps.figures["n_points"] <= 75 and POLISH_PER_DIM * 3 >= 75
    assert steps.figures["polish"] == 75 - steps.figures["n_points"]
    start = min(rec.value for rec in r.archive.records() if rec.status == "evaluated" and rec.id < polish[0].id)
    assert r.fun - 1.0 < 1e-6 < start - 1.0 and r.fun - 1.0 < 1e-3 * (plain.fun - 1.0)
    assert r.fun == min(rec.value for rec in r.archive.records() if rec.status == "evaluated")
    # no point evaluated twice through different rounding: the objective is still found noise-free afterwards
    merged = r.archive.cleaned()
    assert not (merged.spread[merged.counts > 1] > 0).any() and r.optimizer.history[-1]["deterministic"]
    if len(polish) < steps.figures["polish"]:  # converged early: the rest went back to the GA, which spent it
        back = next(s for s in r.stop_reasons if s.rule == POLISH_KIND)
        assert back.figures["returned"] == 75 - steps.figures["n_points"] - len(polish)
        assert r.archive.records()[-1].source == "ga"


def test_a_noisy_run_keeps_its_final_confirmation():
    # a noisy objective's reserve stays the final confirmation's (0021): no polish
    rng = np.random.default_rng(0)
    r = tao_opt.minimize(lambda x: rosenbrock(np.asarray(x) / 2.0) + 0.01 * rng.standard_normal(), [(-5, 5)] * 2,
                         max_evaluations=450, seed=1, progress=False)  # fmt: skip
    assert not r.archive.records(source=POLISH_KIND)


def test_a_resumed_long_ascent_replays_from_the_archive_in_a_loop_not_a_recursion():
    """A resumed run builds the stage again on the archive that holds its points: each batch is known, and
    the stage goes through them without evaluating. The first version recursed about 8 frames per accepted
    step (a RecursionError past about 125 steps); the replay now runs at a fixed depth."""
    n = 10
    space = SearchSpace.from_bounds([(-2, 2)] * n)
    start = np.full(n, -0.5)
    arch = archive_with(space, rosenbrock, start[None])
    kw = dict(maximize=False, max_evaluations=20_000, noise_level=0.0, step=0.05)
    first = QuasiNewton(start, archive=arch, space=space, **kw)
    drive(first, rosenbrock)
    assert first.n_accepted > 40  # 73 steps
    n_records = len(arch)
    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(len(inspect.stack()) + 150)  # the recursion needed 8 n_accepted > 300 frames
    try:
        again = QuasiNewton(start, archive=arch, space=space, **kw)
    finally:
        sys.setrecursionlimit(limit)
    assert again.stopped and again.n_evaluations == 0 and len(arch) == n_records
    assert again.n_accepted == first.n_accepted and again.best.value == first.best.value


def test_a_step_as_long_as_the_box_and_values_near_the_float_range_end_the_stage_cleanly():
    """The longest step allowed (the box's diagonal) clips its trials to the face and shrinks from there; an
    overlong one (1e300) is refused, where it divided by 16 about 250 times in a recursion."""
    space = SearchSpace.from_bounds([(0, 1)])
    f = lambda x: float(-((x[0] - 0.5) ** 2))  # noqa: E731
    st = QuasiNewton([0.4], archive=Archive(space=space), space=space, step=1.0)
    drive(st, f)
    assert st.stopped and abs(st.best.x[0] - 0.5) < 1e-6
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        steep = QuasiNewton([0.4], archive=Archive(space=space), space=space, step=1.0)
        drive(steep, lambda x: float(1e149 * np.tanh(1e3 * (x[0] - 0.4))))
    assert steep.stopped and steep.best.value >= 0.0


def test_a_coarse_duplicate_tolerance_widens_the_stencil_instead_of_merging_it_into_the_start():
    """A user's Archive(duplicate_tol=1e-6): a stencil at 1e-7 of the box would merge with the start (a zero
    gradient, or a repeat that disagrees). It lies at 10 tolerances instead."""
    space = SearchSpace.from_bounds([(-1, 1)] * 2)
    f = lambda x: float(-np.sum((np.asarray(x) - 0.3) ** 2))  # noqa: E731
    for known_start in (True, False):
        arch = Archive(space=space, duplicate_tol=1e-6)
        if known_start:
            arch.add_evaluated([[0.05, -0.4]], [f([0.05, -0.4])])
        st = QuasiNewton([0.05, -0.4], archive=arch, space=space, noise_level=1e-12)
        drive(st, f)
        assert st.n_accepted > 0 and np.allclose(st.best.x, 0.3, atol=1e-5)
        merged = arch.cleaned()
        assert merged.spread.max() == 0.0 and merged.counts.max() == 1  # no repeat, let alone one that disagrees


def test_an_unbound_archive_gets_the_space_and_the_stencil_is_not_taken_for_repeats():
    """Without a bound space the archive cleaned in raw units, where a box 1e-6 wide makes every stencil point
    a repeat of the start: a zero gradient and a hand-back on a smooth bowl. The stage binds its space."""
    space = SearchSpace.from_bounds([(0, 1e-6)] * 2)
    f = lambda x: float(-np.sum((np.asarray(x) * 1e6 - 0.3) ** 2))  # noqa: E731
    arch = Archive()
    arch.add_evaluated([[0.5e-7, 0.6e-7], [9e-7, 1e-7]], [f([0.5e-7, 0.6e-7]), f([9e-7, 1e-7])])
    st = QuasiNewton([0.5e-7, 0.6e-7], archive=arch, space=space, noise_level=1e-12)
    assert arch.space == space
    drive(st, f)
    assert st.n_accepted > 0 and st.best.value > -1e-8


def test_a_box_too_narrow_for_the_stencil_hands_back_without_asking():
    space = SearchSpace.from_bounds([(1.0, 1.0 + 1e-15)] * 2)  # a few floats wide
    st = QuasiNewton([1.0 + 4e-16] * 2, archive=Archive(space=space), space=space)
    assert st.stopped and st.stop().rules == [HAND_BACK] and st.ask() == []
    assert "too narrow" in st.stop().reasons[0].message


def test_best_is_none_while_the_center_has_no_evaluation():
    """The start's evaluation failed: no point of the archive is the stage's answer (not the nearest one)."""
    space = SearchSpace.from_bounds([(-1, 1)] * 2)
    arch = archive_with(space, lambda x: 10.0, np.array([[0.9, 0.9]]))
    st = QuasiNewton([0.0, 0.0], archive=arch, space=space)
    cs = st.ask()
    st.tell(cs, [float("nan")] * len(cs))
    assert st.stopped and st.best is None


def test_values_near_the_bottom_of_the_float_range_end_the_ascent_cleanly():
    """A gradient change whose square underflows to 0 skipped the BFGS update's division (ZeroDivisionError)."""
    space = SearchSpace.from_bounds([(-1, 1)] * 2)
    f = lambda x: 1e-300 * -float(np.sum((np.asarray(x) - 0.3) ** 2))  # noqa: E731
    st = QuasiNewton([-0.26, -0.26], archive=Archive(space=space), space=space)
    drive(st, f)
    assert st.stopped and st.best is not None and np.allclose(st.best.x, 0.3, atol=1e-4)
