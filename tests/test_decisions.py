"""Recommendation rules: on hand-made facts (each rule and its threshold) and on analysed data."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from tao_opt.decisions import (
    DEFAULT_MAX_MULTISTART,
    EXPAND_BOUNDS_SPACING_FACTOR,
    Advice,
    LandscapeFacts,
    Recommendation,
    box_exit_distance,
    decide,
    default_min_points,
    local_spacing,
    recommend,
)

R = Recommendation


def facts(**kw) -> LandscapeFacts:
    base = dict(
        n_points=200, n_dims=2, min_points=15, noise_level=0.01, noise_source="data", noise_multiple=2.0, eps=0.02,
        curve="exact", persistent_exact=1, persistent_erm=1, persistent=(7,), best_index=7, best_value=1.0,
        best_kind="interior", best_on_bounds=False, best_L=199, depth=5, direction=None, eps_single_maximum=0.0,
        box_distance=None, spacing=0.02,
    )
    base.update(kw)
    return LandscapeFacts(**base)


# ---------------------------------------------------------------------- enum and Advice


def test_recommendation_values_and_str():
    assert [r.value for r in R] == [
        "continue-ga", "gradient-ascent", "multistart-gradient-ascent", "ridgeline-extrapolation", "expand-bounds"
    ]
    assert R.GRADIENT_ASCENT == "gradient-ascent"
    assert str(R.RIDGELINE) == "ridgeline-extrapolation"
    assert R("expand-bounds") is R.EXPAND_BOUNDS


def test_advice_compares_with_enum_and_string_and_str_is_text():
    a = decide(facts())
    assert a == R.GRADIENT_ASCENT
    assert a == "gradient-ascent"
    assert a != "continue-ga"
    assert a != R.MULTISTART
    assert str(a) == a.text
    assert "N_L = 0.01" in a.text and "eps = 2 N_L = 0.02" in a.text and "L = 199" in a.text and "depth 5" in a.text
    assert a.starts == [7]
    json.dumps(a.to_dict())
    assert hash(a) == hash("gradient-ascent")


# ---------------------------------------------------------------------- each rule


def test_too_sparse_is_continue_ga_with_the_numbers():
    a = decide(facts(n_points=14, min_points=15))
    assert a == R.CONTINUE_GA
    assert "14 cleaned points" in a.text and "15" in a.text and a.figures["n_points"] == 14


def test_min_points_boundary_exactly_min_points_decides():
    assert decide(facts(n_points=15, min_points=15)) == R.GRADIENT_ASCENT


def test_unknown_noise_waits():
    a = decide(facts(noise_level=None, eps=None, noise_source="none", persistent_exact=None, persistent=()))
    assert a == R.CONTINUE_GA
    assert "cannot be estimated" in a.text


@pytest.mark.parametrize("n,expected", [(2, R.MULTISTART), (5, R.MULTISTART), (6, R.CONTINUE_GA), (40, R.CONTINUE_GA)])
def test_number_of_persistent_maxima(n, expected):
    rows = tuple(range(n))
    a = decide(facts(persistent_exact=n, persistent=rows, best_index=0))
    assert a == expected
    if expected == R.MULTISTART:
        assert a.starts == list(rows)[:DEFAULT_MAX_MULTISTART]


def test_max_multistart_is_the_limit():
    f = facts(persistent_exact=3, persistent=(0, 1, 2), best_index=0)
    assert decide(f, max_multistart=3) == R.MULTISTART
    assert decide(f, max_multistart=2) == R.CONTINUE_GA


def test_multistart_also_ascends_from_persistent_one_sided_maxima():
    # two interior maxima and one one-sided: ascents from all three, the interior ones first (0035)
    f = facts(persistent_exact=2, persistent=(0, 4), persistent_one_sided=(9, 4), best_index=0)
    a = decide(f)
    assert a == R.MULTISTART and a.starts == [0, 4, 9]
    assert "1 persistent one-sided minimum" in a.text or "1 persistent one-sided maximum" in a.text
    # the interior ones first: the limit cuts the one-sided ones
    assert decide(f, max_multistart=2).starts == [0, 4]
    assert "one-sided" not in decide(f, max_multistart=2).text
    # a single interior maximum: no multistart, whatever the one-sided ones
    assert decide(facts(persistent_one_sided=(9,))) == R.GRADIENT_ASCENT


def test_data_rising_toward_an_unsampled_peak_gets_an_ascent_from_its_slope():
    # two small bumps inside the sampled half of the box; a higher, wider peak beyond the data's edge
    # (x = 0.6) whose slope the data holds: the analysis finds a persistent one-sided maximum there
    rng = np.random.default_rng(5)

    def f(X):
        bump = lambda c, h, w: h * np.exp(-np.sum((X - c) ** 2, axis=1) / (2 * w * w))  # noqa: E731
        return bump(np.array([0.15, 0.3]), 0.6, 0.06) + bump(np.array([0.35, 0.75]), 0.5, 0.06) + bump(
            np.array([0.9, 0.5]), 1.0, 0.2)

    X = jittered_grid(rng, 24, 0.0, 1.0)
    X = X[X[:, 0] <= 0.6]
    X, y = _with_close_pairs(rng, X, f, 0.002)
    report = _analyze(X, y, [(0, 1)] * 2)
    a = recommend(report)
    assert a == R.MULTISTART
    starts = report.X[np.asarray(a.starts)]
    assert len(a.starts) == 3
    assert np.linalg.norm(starts[:2] - np.array([[0.15, 0.3], [0.35, 0.75]]), axis=1).max() < 0.05
    assert starts[2, 0] > 0.55 and abs(starts[2, 1] - 0.5) < 0.1  # on the slope of the unsampled peak


def test_multimodal_beats_one_sided_best():
    f = facts(persistent_exact=3, persistent=(1, 2, 3), best_index=0, best_kind="one-sided",
              direction=np.array([1.0, 0.0]), box_distance=0.5)
    assert decide(f) == R.MULTISTART


def test_one_sided_with_room_is_ridgeline_and_close_box_is_expand_bounds():
    e = np.array([0.6, 0.8])
    room = facts(persistent_exact=0, persistent=(), best_kind="one-sided", direction=e, box_distance=0.3, spacing=0.02)
    a = decide(room)
    assert a == R.RIDGELINE and np.allclose(a.direction, e) and a.starts == [7]
    assert "0.3" in a.text and "0.02" in a.text
    # the threshold: box distance <= factor * spacing, and the data rises into the face
    rising = dict(wall_distance=0.01, wall_normal=np.array([0.0, 1.0]), wall_slope=0.5, wall_slope_se=0.1)
    at = replace(room, box_distance=EXPAND_BOUNDS_SPACING_FACTOR * 0.02, **rising)
    assert decide(at) == R.EXPAND_BOUNDS
    above = replace(room, box_distance=EXPAND_BOUNDS_SPACING_FACTOR * 0.02 * 1.01, **rising)
    assert decide(above) == R.RIDGELINE
    on = replace(room, best_on_bounds=True, box_distance=0.3, **rising)
    assert decide(on) == R.EXPAND_BOUNDS
    # close to the face but the data does not rise into it (slope within 3 standard errors): no expansion
    flat = replace(at, wall_slope=0.25)
    assert decide(flat) == R.RIDGELINE
    # the text states the comparison that holds: room beyond the point, or a near box the data does not rise into
    assert "leaves room" in decide(room).text and "> 1 x local spacing" in decide(room).text
    assert "leaves room" not in decide(flat).text and "does not rise into the face" in decide(flat).text


def test_interior_best_rising_into_the_wall_is_expand_bounds():
    normal = np.array([1.0, 0.0])
    f = facts(wall_distance=0.001, wall_normal=normal, wall_slope=0.5, wall_slope_se=0.1, spacing=0.002)
    a = decide(f)
    assert a == R.EXPAND_BOUNDS and np.allclose(a.direction, normal)
    assert decide(replace(f, wall_slope=0.25)) == R.GRADIENT_ASCENT  # 2.5 se: not significant
    assert decide(replace(f, wall_distance=0.003)) == R.GRADIENT_ASCENT  # farther than one local spacing
    assert decide(replace(f, wall_slope=None, wall_slope_se=None)) == R.GRADIENT_ASCENT  # face out of reach


def test_nothing_persists_is_continue_ga():
    assert decide(facts(persistent_exact=0, persistent=())) == R.CONTINUE_GA


def test_erm_curve_reads_its_own_count():
    f = facts(curve="erm", persistent_exact=1, persistent_erm=3, persistent=(7, 3, 4))
    assert decide(f) == R.MULTISTART
    assert decide(replace(f, curve="exact", persistent=(7,))) == R.GRADIENT_ASCENT


# ---------------------------------------------------------------------- validation


@pytest.mark.parametrize("kw,word", [
    ({"noise_multiple": 0}, "noise_multiple"), ({"noise_multiple": float("nan")}, "noise_multiple"),
    ({"curve": "tight"}, "curve"), ({"max_multistart": 1}, "max_multistart"), ({"max_multistart": 2.5}, "max_multistart"),
    ({"min_points": 0}, "min_points"), ({"noise_level": -1.0}, "noise_level"), ({"noise_level": True}, "noise_level"),
])
def test_recommend_rejects_bad_options_naming_them(kw, word):
    with pytest.raises(ValueError, match=word):
        recommend(object(), **kw)


def test_default_min_points():
    assert default_min_points(1) == 10 and default_min_points(4) == 25 and default_min_points(10) == 55
    with pytest.raises(ValueError, match="n_dims"):
        default_min_points(0)


# ---------------------------------------------------------------------- geometry


def test_box_exit_distance():
    assert box_exit_distance(np.array([0.5, 0.5]), np.array([1.0, 0.0])) == pytest.approx(0.5)
    assert box_exit_distance(np.array([0.5, 0.5]), np.array([1.0, 1.0])) == pytest.approx(math.sqrt(0.5))
    assert box_exit_distance(np.array([0.2, 0.9]), np.array([-1.0, 0.0])) == pytest.approx(0.2)
    assert box_exit_distance(np.array([1.0, 0.3]), np.array([1.0, 0.0])) == 0.0
    assert box_exit_distance(np.array([0.5]), np.array([0.0])) == math.inf


def test_local_spacing_of_a_grid():
    g = np.linspace(0, 1, 11)
    U = np.array([(a, b) for a in g for b in g])
    assert local_spacing(U, 60) == pytest.approx(0.1)


# ---------------------------------------------------------------------- on analysed data


def _analyze(X, y, bounds, **kw):
    from tao_opt.analysis import analyze

    return analyze(X, y, bounds=bounds, levels=0, noise_multiples=(2.0,), compute_mds=False, **kw)


def _with_close_pairs(rng, X, f, sigma, n_pairs=40, d=1e-4):
    """Add near-repeats (so that the noise level can be estimated) of random rows."""
    rows = rng.choice(X.shape[0], n_pairs, replace=False)
    Xc = np.clip(X[rows] + d * rng.standard_normal(X[rows].shape), 0, 1)
    X2 = np.vstack([X, Xc])
    return X2, f(X2) + sigma * rng.standard_normal(X2.shape[0])


def test_bowl_data_gives_gradient_ascent():
    rng = np.random.default_rng(0)
    f = lambda X: 1 - np.sum((X - 0.5) ** 2, axis=1)
    X = np.clip(0.5 + 0.15 * rng.standard_normal((300, 3)), 0, 1)
    X, y = _with_close_pairs(rng, X, f, 0.005)
    a = recommend(_analyze(X, y, [(0, 1)] * 3))
    assert a == R.GRADIENT_ASCENT
    assert a.figures["noise_source"] == "data" and a.figures["n_persistent"] == 1


def jittered_grid(rng, n_side, lo, hi, dim=2):
    """A stratified sample of the box [lo, hi]^dim: one point per grid cell (no random gaps at the edges)."""
    g = lo + (np.arange(n_side) + 0.5) / n_side * (hi - lo)
    grid = np.stack(np.meshgrid(*[g] * dim, indexing="ij"), axis=-1).reshape(-1, dim)
    return grid + rng.uniform(-0.25, 0.25, grid.shape) * (hi - lo) / n_side


def test_subbox_data_gives_ridgeline_pointing_out():
    rng = np.random.default_rng(1)
    f = lambda X: -np.sum((X - 0.8) ** 2, axis=1)
    X = jittered_grid(rng, 12, 0.0, 0.5)
    X, y = _with_close_pairs(rng, X, f, 0.002)
    a = recommend(_analyze(X, y, [(0, 1)] * 2))
    assert a == R.RIDGELINE
    assert a.direction @ np.array([1, 1]) / math.sqrt(2) > 0.8  # towards (0.8, 0.8)


def test_maximum_beyond_the_box_gives_expand_bounds():
    rng = np.random.default_rng(2)
    f = lambda X: -np.sum((X - np.array([1.3, 0.5])) ** 2, axis=1)
    X = rng.uniform(0, 1, (150, 2))
    X, y = _with_close_pairs(rng, X, f, 0.002)
    a = recommend(_analyze(X, y, [(0, 1)] * 2))
    assert a == R.EXPAND_BOUNDS
    assert a.direction[0] > 0.9
    # uniform samples stop short of the face: the advice stands, but the data does not press on the
    # box yet, so a run with a fixed box goes on (pipeline: expand-bounds-deferred)
    assert a.figures["wall_distance"] > 1e-3 and a.figures["best_on_box"] is False


def test_rastrigin_data_never_single_maximum():
    rng = np.random.default_rng(3)
    f = lambda X: -(20 + np.sum(X**2 - 10 * np.cos(2 * np.pi * X), axis=1))
    X = rng.uniform(-5.12, 5.12, (500, 2))
    Xc = X[:40] + 1e-4 * rng.standard_normal((40, 2))
    X = np.clip(np.vstack([X, Xc]), -5.12, 5.12)
    y = f(X) + 0.1 * rng.standard_normal(X.shape[0])
    a = recommend(_analyze(X, y, [(-5.12, 5.12)] * 2))
    assert a in (R.CONTINUE_GA, R.MULTISTART)
    assert a.figures["n_persistent"] > 5


def test_no_close_pairs_waits_and_user_noise_level_decides():
    rng = np.random.default_rng(4)
    X = jittered_grid(rng, 8, 0.3, 0.7)  # cells 0.05 wide, jitter +-0.0125: no pair closer than 0.025
    y = 1 - np.sum((X - 0.5) ** 2, axis=1) + 0.001 * rng.standard_normal(X.shape[0])
    report = _analyze(X, y, [(0, 1)] * 2)
    assert report.noise.method == "nearest pairs"
    waiting = recommend(report)
    assert waiting == R.CONTINUE_GA and waiting.figures["noise_source"] == "none"
    given = recommend(report, noise_level=0.001)
    assert given == R.GRADIENT_ASCENT and given.figures["noise_source"] == "user"
    assert given.figures["eps"] == pytest.approx(0.002)


def test_minimisation_reads_minima():
    rng = np.random.default_rng(5)
    f = lambda X: np.sum((X - 0.5) ** 2, axis=1)
    X = np.clip(0.5 + 0.15 * rng.standard_normal((200, 2)), 0, 1)
    X, y = _with_close_pairs(rng, X, f, 0.002)
    a = recommend(_analyze(X, y, [(0, 1)] * 2, maximize=False))
    assert a == R.GRADIENT_ASCENT
    assert a.figures["best_value"] == pytest.approx(float(np.min(_analyze(X, y, [(0, 1)] * 2, maximize=False).y)))


def test_report_recommendation_property_uses_recommend():
    rng = np.random.default_rng(6)
    f = lambda X: 1 - np.sum((X - 0.5) ** 2, axis=1)
    X = np.clip(0.5 + 0.15 * rng.standard_normal((200, 2)), 0, 1)
    X, y = _with_close_pairs(rng, X, f, 0.002)
    report = _analyze(X, y, [(0, 1)] * 2)
    assert isinstance(report.recommendation, Advice)
    assert report.recommendation == recommend(report).recommendation
