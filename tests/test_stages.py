"""Follow-up stages: regression and ridge numerics, and each stage's ask/tell behaviour on seeded synthetic data."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.stages import drive

from tao_opt.archive import Archive
from tao_opt.candidate import BestPoint, Candidate
from tao_opt.decisions import Advice, Recommendation
from tao_opt.space import SearchSpace
from tao_opt.stages import GradientAscent, MultistartGradientAscent, RidgelineExtrapolation, make_stage
from tao_opt.topology.regression import gradient_is_significant, local_regression, noise_sd_from_level
from tao_opt.topology.ridge import fit_ridgeline, knn_smooth, ridge_points, ridgeline_at, ridgeline_tangent




# ---------------------------------------------------------------------- regression numerics


def test_noise_sd_from_level():
    assert noise_sd_from_level(2 / math.sqrt(math.pi)) == pytest.approx(1.0)
    assert noise_sd_from_level(None) == 0.0 and noise_sd_from_level(0.0) == 0.0


def test_local_regression_recovers_a_plane_and_its_uncertainty_shrinks_with_points():
    rng = np.random.default_rng(0)
    g = np.array([0.3, -0.2, 0.1])
    ses = []
    for m in (40, 400):
        U = rng.uniform(0.4, 0.6, (m, 3))
        y = 1.0 + (U - 0.5) @ g + 0.001 * rng.standard_normal(m)
        model = local_regression(U, y, np.full(3, 0.5), 0.1, radius=1.0)
        assert np.allclose(model.gradient, g, atol=6 * model.gradient_se.max())
        assert model.value == pytest.approx(1.0, abs=0.001)
        ses.append(model.gradient_se.max())
        assert gradient_is_significant(model)
    assert ses[1] < ses[0] / 2


def test_local_regression_quadratic_terms_and_flat_data_is_not_significant():
    rng = np.random.default_rng(1)
    U = rng.uniform(0, 1, (300, 2))
    y = -3 * (U[:, 0] - 0.5) ** 2 - 1 * (U[:, 1] - 0.5) ** 2 + 0.001 * rng.standard_normal(300)
    model = local_regression(U, y, np.array([0.5, 0.5]), 0.3, quadratic=True, radius=2.0)
    assert model.curvature == pytest.approx([-3, -1], abs=0.05)
    assert np.linalg.norm(model.gradient) < 0.02
    flat = local_regression(U, 0.01 * rng.standard_normal(300), np.array([0.5, 0.5]), 0.3, noise_sd=0.01)
    assert not gradient_is_significant(flat)


def test_local_regression_validates():
    with pytest.raises(ValueError, match="scale"):
        local_regression(np.zeros((5, 2)), np.zeros(5), np.zeros(2), 0.0)
    with pytest.raises(ValueError, match="coefficients"):
        local_regression(np.zeros((2, 2)), np.zeros(2), np.zeros(2), 1.0)


# ---------------------------------------------------------------------- ridge numerics


def test_ridge_points_pick_the_best_of_each_slice():
    U = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 0.2], [1.0, 0.9], [2.0, 0.5]])
    v = np.array([1.0, 2.0, 5.0, 3.0, 0.0])
    t, rows = ridge_points(U, v, origin=np.zeros(2), direction=np.array([2.0, 0.0]), n_slices=3)
    assert rows.tolist() == [1, 2, 4] and t.tolist() == [0.0, 1.0, 2.0]


def test_fit_ridgeline_reproduces_a_line_and_a_parabola():
    t = np.linspace(0, 1, 6)
    P = np.column_stack([t, 2 * t + 1])
    coefs = fit_ridgeline(t, P, degree=2)
    assert ridgeline_at(coefs, 2.0) == pytest.approx([2.0, 5.0], abs=1e-9)
    assert ridgeline_tangent(coefs, 0.3) == pytest.approx(np.array([1, 2]) / math.sqrt(5))
    Q = np.column_stack([t, t**2])
    assert ridgeline_at(fit_ridgeline(t, Q, degree=2), 1.5) == pytest.approx([1.5, 2.25], abs=1e-9)
    # degree is capped at K - 2: with 3 points a line
    assert fit_ridgeline(t[:3], Q[:3], degree=2).shape == (2, 2)


def test_knn_smooth_is_a_local_mean():
    U = np.array([[0.0], [1.0], [2.0], [10.0]])
    assert knn_smooth(U, np.array([0.0, 3.0, 6.0, 1.0]), k=2)[0] == pytest.approx(1.5)


# ---------------------------------------------------------------------- gradient ascent


def noisy_bowl(rng, dim, sigma, centre=0.6):
    f0 = lambda x: 1 - float(np.sum((np.asarray(x) - centre) ** 2))
    return f0, (lambda x: f0(x) + sigma * rng.standard_normal())


def seeded_archive(rng, space, f, m, lo=0.0, hi=1.0):
    arch = Archive(space=space)
    X = rng.uniform(lo, hi, (m, space.dim))
    arch.add_evaluated(X, [f(x) for x in X])
    return arch


def test_gradient_ascent_climbs_a_noisy_bowl_and_writes_into_the_archive():
    rng = np.random.default_rng(2)
    space = SearchSpace.from_bounds([(-1, 3)] * 4)  # user units: the optimum at 0.6 is 0.4 in normalised units
    f0, f = noisy_bowl(rng, 4, 0.01)
    arch = seeded_archive(rng, space, f, 80)
    start = np.array([2.0, 2.0, -0.5, 0.0])  # f0 = -3.49, far from the optimum at 0.6
    n_before = len(arch)
    st = GradientAscent(start, archive=arch, space=space, noise_level=0.0113, seed=0)
    drive(st, f)
    assert st.stop()
    assert st.stop().rules[0] in ("gradient-within-uncertainty", "improvement-below-noise", "step-below-resolution")
    assert f0(st.best.x) > 1 - 0.01
    assert len(arch) == n_before + st.n_evaluations
    assert {r.source for r in arch.records()[n_before:]} == {"gradient-ascent"}
    assert isinstance(st.best, BestPoint)


def test_newton_finish_improves_a_start_within_one_noise_level_of_the_optimum():
    # start 0.57 N_L below the optimum (N_L = 0.0113): the gradient there is barely resolvable, the curvature still
    # locates the optimum, so the Newton finishing point takes the stage to it
    gaps = {0: [], 4: []}
    kept = []
    for repeats in (0, 4):
        for seed in range(6):
            rng = np.random.default_rng(50 + seed)
            space = SearchSpace.from_bounds([(0, 1)] * 4)
            f0, f = noisy_bowl(rng, 4, 0.01)
            arch = seeded_archive(rng, space, f, 40)
            start = 0.6 + 0.04 * np.array([1, -1, 1, -1.0])  # f0 = 1 - 0.0064
            st = GradientAscent(start, archive=arch, space=space, noise_level=0.0113, seed=seed,
                                finish_repeats=repeats)
            drive(st, f)
            gaps[repeats].append(1.0 - f0(st.best.x))
            finish = st.stop().reasons[0].figures["newton_finish"]
            if repeats:
                kept.append(finish["kept"])
                assert finish["tried"] and finish["distance"] <= 2 * finish["scale"]
            else:
                assert finish is None
    assert all(kept)
    assert max(gaps[4]) < 0.001  # within 0.1 N_L of the optimum on every seed
    assert np.mean(gaps[4]) < 0.5 * np.mean(gaps[0])  # without the finish: about 0.0015 on average


def test_a_sharp_top_refines_the_stencil_and_a_smooth_one_does_not(monkeypatch):
    """Step 6: on a noisy cone (slope 3, N_L = 0.0113) a stencil that rounds the tip off leaves the fitted value
    at the center below the center's own mean; the stage probes again at h / 4. Measured on these seeds: a mean
    loss of 0.0175 without the refinement against 0.0037 with it; the bowl never refines."""
    import tao_opt.stages.gradient as gradient

    tip = np.array([0.6, 0.45])
    default = gradient.REFINEMENTS

    def run(kind, refinements):
        monkeypatch.setattr(gradient, "REFINEMENTS", refinements)
        losses, counts = [], []
        for seed in range(6):
            rng = np.random.default_rng(70 + seed)
            space = SearchSpace.from_bounds([(0, 1)] * 2)
            if kind == "cone":
                f0 = lambda x: 1 - 3.0 * float(np.linalg.norm(np.asarray(x) - tip))  # noqa: E731
                f = lambda x, f0=f0, rng=rng: f0(x) + 0.01 * rng.standard_normal()  # noqa: E731
                start = tip + np.array([0.08, -0.06])
            else:
                f0, f = noisy_bowl(rng, 2, 0.01)
                start = np.array([0.68, 0.54])
            arch = seeded_archive(rng, space, f, 40)
            st = GradientAscent(start, archive=arch, space=space, noise_level=0.0113, seed=seed)
            drive(st, f)
            losses.append(1 - f0(st.best.x))
            counts.append(st.stop().reasons[0].figures["refinements"])
        return np.array(losses), counts

    plain, none = run("cone", 0)
    refined, counts = run("cone", default)
    assert none == [0] * 6 and sum(c > 0 for c in counts) >= 4
    assert np.mean(refined) < 0.3 * np.mean(plain) and np.all(refined <= plain + 1e-3)
    bowl, bowl_counts = run("bowl", default)
    assert bowl_counts == [0] * 6 and bowl.max() < 0.001


def test_gradient_ascent_minimises_when_asked():
    rng = np.random.default_rng(3)
    space = SearchSpace.from_bounds([(0, 1)] * 2)
    f0 = lambda x: float(np.sum((np.asarray(x) - 0.3) ** 2))
    f = lambda x: f0(x) + 0.001 * rng.standard_normal()
    arch = seeded_archive(rng, space, f, 40)
    X, y = arch.points()
    start = X[int(np.argmin(y))]
    st = GradientAscent(start, archive=arch, space=space, maximize=False, noise_level=0.0011, seed=1)
    drive(st, f)
    assert f0(st.best.x) < min(f0(start), 1e-3)


def test_gradient_ascent_stays_in_the_box_when_the_optimum_is_outside():
    rng = np.random.default_rng(4)
    space = SearchSpace.from_bounds([(0, 1)] * 2)
    f = lambda x: float(x[0] + x[1]) + 0.001 * rng.standard_normal()
    arch = seeded_archive(rng, space, f, 30, 0.2, 0.6)
    st = GradientAscent([0.5, 0.5], archive=arch, space=space, noise_level=0.001, seed=0, max_evaluations=150)
    seen = []
    while not st.stop():
        cs = st.ask()
        if not cs:
            break
        seen += [c.x for c in cs]
        st.tell(cs, [f(c.x) for c in cs])
    seen = np.array(seen)
    assert seen.min() >= 0 and seen.max() <= 1
    assert st.best.x.sum() > 1.9


def test_stage_tell_errors_and_failures():
    rng = np.random.default_rng(5)
    space = SearchSpace.from_bounds([(0, 1)] * 2)
    f0, f = noisy_bowl(rng, 2, 0.001)
    arch = seeded_archive(rng, space, f, 30)
    st = GradientAscent([0.5, 0.5], archive=arch, space=space, noise_level=0.001, seed=0)
    cs = st.ask(2)
    assert len(cs) == 2 and all(isinstance(c, Candidate) for c in cs)
    with pytest.raises(KeyError, match="candidate 10000 is unknown"):
        st.tell(10_000, 1.0)
    with pytest.raises(TypeError, match="candidate .*must be a real number"):
        st.tell(cs[0], "1.0")
    assert arch.record(cs[0].id).status == "pending"
    st.tell(cs[0], float("nan"))  # a non-finite value is a failure
    assert arch.record(cs[0].id).status == "failed"
    assert arch.record(cs[0].id).reason == "objective returned a non-finite value nan"
    with pytest.raises(ValueError, match="already told: failed"):
        st.tell(cs[0], 1.0)  # told twice
    with pytest.raises(TypeError, match="reason must be a string"):
        st.tell_failure(cs[1], 5)
    st.tell_failure(cs[1], "solver diverged")
    assert arch.record(cs[1].id).reason == "solver diverged"
    with pytest.raises(ValueError, match="one value per candidate"):
        st.tell(st.ask(2), [1.0])
    (big,) = st.ask(1)
    st.tell(big, 1e300)  # finite, but beyond the magnitude the analysis can square: a failure said as such
    assert arch.record(big.id).status == "failed" and "beyond the largest magnitude" in arch.record(big.id).reason
    with pytest.raises(ValueError, match="n must be"):
        st.ask(0)


def test_stage_budget_stops_it():
    rng = np.random.default_rng(6)
    space = SearchSpace.from_bounds([(0, 1)] * 3)
    f0, f = noisy_bowl(rng, 3, 0.001)
    arch = seeded_archive(rng, space, f, 40)
    st = GradientAscent([0.1, 0.1, 0.1], archive=arch, space=space, noise_level=0.001, seed=0, max_evaluations=12)
    drive(st, f)
    # the budget ran out on a slope: the stage hands the run back to the GA instead of claiming an end
    assert st.n_evaluations == 12 and st.stop().rules == ["hand-back"]
    assert "budget of 12" in st.stop().reasons[0].message
    assert st.ask() == []


@pytest.mark.parametrize("kw,word", [
    (dict(max_evaluations=0), "max_evaluations"), (dict(step=-1.0), "step"), (dict(noise_steps=0), "noise_steps"),
    (dict(patience=0), "patience"), (dict(finish_repeats=-1), "finish_repeats"), (dict(significance=1.0), "significance"), (dict(min_step=0.5), "min_step"),
    (dict(significance="0.9"), "significance must be"), (dict(significance=None), "significance must be"),
])
def test_gradient_ascent_rejects_bad_arguments(kw, word):
    space = SearchSpace.from_bounds([(0, 1)] * 2)
    with pytest.raises(ValueError, match=word):
        GradientAscent([0.5, 0.5], archive=Archive(space=space), space=space, **kw)


def test_gradient_ascent_rejects_a_start_outside_the_box():
    space = SearchSpace.from_bounds([(0, 1)] * 2)
    with pytest.raises(ValueError, match="start"):
        GradientAscent([1.5, 0.5], archive=Archive(space=space), space=space)


# ---------------------------------------------------------------------- multistart


def two_peaks(rng, sigma):
    c1, c2 = np.array([0.25, 0.3]), np.array([0.75, 0.7])
    f0 = lambda x: float(np.exp(-np.sum((np.asarray(x) - c1) ** 2) / 0.02)
                         + 0.95 * np.exp(-np.sum((np.asarray(x) - c2) ** 2) / 0.02))
    return f0, (lambda x: f0(x) + sigma * rng.standard_normal()), (c1, c2)


def test_multistart_climbs_each_peak_interleaved():
    rng = np.random.default_rng(7)
    space = SearchSpace.from_bounds([(0, 1)] * 2)
    f0, f, (c1, c2) = two_peaks(rng, 0.005)
    arch = seeded_archive(rng, space, f, 60)
    starts = np.array([c1 + [0.08, -0.06], c2 + [-0.07, 0.08]])
    st = MultistartGradientAscent(starts, archive=arch, space=space, noise_level=0.0056, seed=0)
    first = st.ask(4)
    owners = {st.ascents.index(next(a for a in st.ascents if a.owns(c.id))) for c in first}
    assert owners == {0, 1}  # round-robin across the ascents
    st.tell(first, [f(c.x) for c in first])
    drive(st, f)
    assert st.stop()
    centers = st.centers
    assert np.linalg.norm(centers[0] - c1) < 0.05 and np.linalg.norm(centers[1] - c2) < 0.05
    assert f0(st.best.x) > 0.99


# ---------------------------------------------------------------------- ridgeline


def test_ridgeline_moves_beyond_the_data_and_improves():
    rng = np.random.default_rng(8)
    space = SearchSpace.from_bounds([(0, 1)] * 2)
    f0 = lambda x: -float(np.sum((np.asarray(x) - 0.8) ** 2))
    f = lambda x: f0(x) + 0.002 * rng.standard_normal()
    arch = seeded_archive(rng, space, f, 150, 0.0, 0.5)
    X, y = arch.points()
    i = int(np.argmax(y))
    st = RidgelineExtrapolation(X[i], [1.0, 1.0], archive=arch, space=space, noise_level=0.00226, seed=0)
    asked = []
    while not st.stop():
        cs = st.ask()
        if not cs:
            break
        asked += [c.x for c in cs]
        st.tell(cs, [f(c.x) for c in cs])
    asked = np.array(asked)
    assert asked.max(axis=0).min() > 0.6  # well beyond the sampled sub-box [0, 0.5]^2
    assert f0(st.best.x) > f0(X[i]) + 0.1
    # the ridge stops rising near 0.8: it hands back (its maximum unresolved), or ends at its budget or the box
    assert st.stop().rules[0] in ("hand-back", "max-evaluations", "at-bounds")


def test_ridgeline_stops_at_the_bounds():
    rng = np.random.default_rng(9)
    space = SearchSpace.from_bounds([(0, 1)] * 2)
    f = lambda x: float(x[0]) + 0.001 * rng.standard_normal()
    arch = seeded_archive(rng, space, f, 80, 0.0, 0.7)
    X, y = arch.points()
    st = RidgelineExtrapolation(X[int(np.argmax(y))], [1.0, 0.0], archive=arch, space=space, noise_level=0.001,
                                seed=0, lateral=False, max_evaluations=400)
    drive(st, f)
    assert st.stop().rules == ["at-bounds"]
    assert st.best.x[0] > 0.98


def test_ridgeline_that_stops_rising_hands_back_to_the_ga():
    # values rise up to x0 = 0.6 and fall beyond: the ridge leaves the data (x0 <= 0.5), improves, then stops
    # rising; its few probes do not resolve the maximum, so the run goes back to the GA (not a final answer)
    rng = np.random.default_rng(11)
    space = SearchSpace.from_bounds([(0, 1)] * 2)
    f0 = lambda x: -float((x[0] - 0.6) ** 2 + 0.1 * (x[1] - 0.5) ** 2)
    f = lambda x: f0(x) + 0.001 * rng.standard_normal()
    arch = seeded_archive(rng, space, f, 120, 0.0, 0.5)
    X, y = arch.points()
    i = int(np.argmax(y))
    st = RidgelineExtrapolation(X[i], [1.0, 0.0], archive=arch, space=space, noise_level=0.0011, seed=0,
                                lateral=False)
    drive(st, f)
    reason = st.stop().reasons[0]
    assert reason.rule == "hand-back" and "not resolved" in reason.message
    assert f0(st.best.x) > f0(X[i]) + 0.001  # it did improve on its start before it stalled
    assert reason.figures["improvement"] > 0.0011


def test_ridgeline_leaving_the_box_without_improving_hands_back():
    # flat along the ridge direction: the curve reaches the face with nothing above the start by N_L
    rng = np.random.default_rng(12)
    space = SearchSpace.from_bounds([(0, 1)] * 2)
    f = lambda x: -float((x[1] - 0.5) ** 2) + 0.001 * rng.standard_normal()
    arch = seeded_archive(rng, space, f, 150, 0.0, 0.97)
    X, y = arch.points()
    start = X[int(np.argmax(X[:, 0] - 5 * np.abs(X[:, 1] - 0.5)))]  # near the x0 = 1 face, on the ridge
    st = RidgelineExtrapolation(start, [1.0, 0.0], archive=arch, space=space, noise_level=0.0011, seed=0,
                                lateral=False, step=0.05, patience=10)
    drive(st, f)
    reason = st.stop().reasons[0]
    assert reason.rule == "hand-back" and "leaves the search box" in reason.message
    assert reason.figures["improvement"] <= 0.0011


def test_ridgeline_rejects_a_zero_direction():
    space = SearchSpace.from_bounds([(0, 1)] * 2)
    with pytest.raises(ValueError, match="direction"):
        RidgelineExtrapolation([0.5, 0.5], [0.0, 0.0], archive=Archive(space=space), space=space)


@pytest.mark.parametrize("kw, match", [
    ({"direction": "ab"}, "direction must be a finite non-zero vector"), ({"noise_multiple": "2"}, "noise_multiple must be"),
    ({"noise_multiple": True}, "noise_multiple must be"), ({"growth": "1.5"}, "growth must be"), ({"growth": True}, "growth must be"),
    ({"lateral": "no"}, "lateral must be"), ({"lateral": None}, "lateral must be"), ({"step": "0.1"}, "step must be"),
    ({"step": True}, "step must be"), ({"step": 1e300}, "step must be"), ({"step": 1e-300}, "step must be"),
])  # fmt: skip
def test_ridgeline_refuses_badly_typed_or_out_of_range_options_naming_them(kw, match):
    # each was accepted (lateral="no" meant lateral probes on) or failed inside numpy without naming its argument
    space = SearchSpace.from_bounds([(0, 1)] * 2)
    archive = Archive(space=space)
    X = np.random.default_rng(0).uniform(0, 1, (30, 2))
    archive.add_evaluated(X, X.sum(axis=1))
    args = {"direction": [1.0, 0.0], **kw}
    with pytest.raises(ValueError, match=match):
        RidgelineExtrapolation([0.5, 0.5], archive=archive, space=space, **args)


def test_gradient_best_is_none_while_the_center_has_no_evaluation():
    """Every evaluation failed: the stage's answer is no point, not the nearest archive point anywhere."""
    space = SearchSpace.from_bounds([(-1, 1)] * 2)
    archive = Archive(space=space)
    archive.add_evaluated([[-0.40, -0.15]], [1.0])
    st = GradientAscent([-0.26, -0.26], archive=archive, space=space, noise_level=0.01)
    drive(st, lambda x: float("nan"))
    assert st.stopped and st.best is None


# ---------------------------------------------------------------------- make_stage


def advice(rec, starts=(0,), direction=None, x=None):
    figures = {"noise_level": 0.001}
    return Advice(rec, f"{rec.value}: test", figures, list(starts), direction,
                  None if x is None else np.asarray(x, dtype=float))


def test_make_stage_builds_the_named_stage():
    rng = np.random.default_rng(10)
    space = SearchSpace.from_bounds([(0, 1)] * 2)
    f0, f = noisy_bowl(rng, 2, 0.001)
    arch = seeded_archive(rng, space, f, 40)
    g = make_stage(advice(Recommendation.GRADIENT_ASCENT, x=[[0.4, 0.4]]), archive=arch, space=space, maximize=True)
    assert isinstance(g, GradientAscent) and g.noise_level == 0.001 and g.source == "gradient-ascent"
    m = make_stage(advice(Recommendation.MULTISTART, (0, 1), x=[[0.4, 0.4], [0.7, 0.7]]), archive=arch, space=space,
                   maximize=True)
    assert isinstance(m, MultistartGradientAscent) and len(m.ascents) == 2
    r = make_stage(advice(Recommendation.RIDGELINE, direction=np.array([1.0, 0.0]), x=[[0.4, 0.4]]), archive=arch,
                   space=space, maximize=True, max_evaluations=9)
    assert isinstance(r, RidgelineExtrapolation) and r.max_evaluations == 9


@pytest.mark.parametrize("rec,word", [(Recommendation.CONTINUE_GA, "continue-ga"),
                                      (Recommendation.EXPAND_BOUNDS, "expand-bounds")])
def test_make_stage_refuses_what_has_no_stage(rec, word):
    space = SearchSpace.from_bounds([(0, 1)] * 2)
    with pytest.raises(ValueError, match=word):
        make_stage(advice(rec, x=[[0.5, 0.5]]), archive=Archive(space=space), space=space, maximize=True)
    with pytest.raises(TypeError, match="Advice"):
        make_stage("gradient-ascent", archive=Archive(space=space), space=space, maximize=True)


def test_stage_takes_bounds_pairs_and_refuses_another_space_or_no_archive():
    rng = np.random.default_rng(6)
    space = SearchSpace.from_bounds([(0, 1)] * 2)
    _, f = noisy_bowl(rng, 2, 0.001)
    arch = seeded_archive(rng, space, f, 30)
    st = GradientAscent([0.5, 0.5], archive=arch, space=[(0, 1), (0, 1)], noise_level=0.001, seed=0)
    assert st.space == space
    with pytest.raises(ValueError, match="differs from the archive's space"):
        GradientAscent([0.25, 0.5], archive=arch, space=[(0, 0.5), (0, 1)], noise_level=0.001)
    wide = GradientAscent([0.5, 0.5], archive=arch, space=[(0, 2), (0, 1)], noise_level=0.001)  # after an expansion
    assert wide.space.upper[0] == 2
    with pytest.raises(TypeError, match="archive must be a tao_opt Archive"):
        GradientAscent([0.5, 0.5], archive=None, space=space, noise_level=0.001)


@pytest.mark.parametrize("kw, match", [({"seed": "a"}, "seed must be None"), ({"seed": -1}, "seed must be None"),
                                       ({"noise_level": "abc"}, "noise_level must be"),
                                       ({"noise_level": True}, "noise_level must be")])
@pytest.mark.parametrize("kind", ["gradient", "ridgeline", "multistart"])
def test_stage_seed_and_noise_level_are_checked_naming_them(kind, kw, match):
    # numpy's own TypeError, float("abc")'s message, or True taken as N_L = 1 before
    space = SearchSpace.from_bounds([(0, 1), (0, 1)])
    archive = Archive()
    X = np.random.default_rng(0).uniform(0, 1, (30, 2))
    archive.add_evaluated(X, X.sum(axis=1))
    make = {
        "gradient": lambda: GradientAscent([0.5, 0.5], archive=archive, space=space, **kw),
        "ridgeline": lambda: RidgelineExtrapolation([0.5, 0.5], [1.0, 0.0], archive=archive, space=space, **kw),
        "multistart": lambda: MultistartGradientAscent([[0.5, 0.5]], archive=archive, space=space, **kw),
    }[kind]
    with pytest.raises(ValueError, match=match):
        make()


def test_a_zero_step_at_an_interior_optimum_is_convergence_not_the_box():
    space = SearchSpace.from_bounds([(0, 1), (0, 1)])
    archive = Archive(space=space)

    def f(x):
        return -float(np.sum((np.asarray(x) - 0.3) ** 2))

    X = np.random.default_rng(0).uniform(0, 1, (40, 2))
    archive.add_evaluated(X, [f(x) for x in X])
    stage = GradientAscent([0.5, 0.5], archive=archive, space=space)
    while not stage.stop():
        for c in stage.ask():
            stage.tell(c, f(c.x))
    assert np.allclose(stage.best.x, 0.3, atol=1e-6)
    rules = [r.rule for r in stage.stop().reasons]
    assert "at-bounds" not in rules  # "the ascent direction points out of the box" before, at (0.3, 0.3)
