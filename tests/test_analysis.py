"""tao_opt.analyze: the paper's maxima, noise, ERM and exact persistence, report, bad input."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial.distance import cdist, pdist, squareform

from tao_opt import analyze
from tao_opt.topology.maxima import HullCache, classify_maxima
from tao_opt.topology.noise import data_diameter


def bowl(X: np.ndarray) -> np.ndarray:
    return -((X - 0.4) ** 2).sum(axis=1)


def rippled(rng: np.random.Generator, m: int, n: int, noise: float = 0.02):
    X = rng.random((m, n))
    return X, np.sin(6 * X).sum(axis=1) + noise * rng.standard_normal(m)


def brute_force_maxima(X: np.ndarray, y: np.ndarray) -> dict[int, tuple[str, int]]:
    """The definition with a full distance matrix and an independent LP (tests only)."""
    m, n = X.shape
    D = squareform(pdist(X))
    out = {}
    for i in range(m):
        order = np.argsort(D[i], kind="stable")[1:]
        lower = y[order] < y[i]
        L = int(np.argmin(lower)) if not lower.all() else m - 1
        if L < n + 1:
            continue
        diffs = X[order[:L]] - X[i]
        res = linprog(np.zeros(L), A_eq=np.vstack([diffs.T, np.ones((1, L))]),
                      b_eq=np.r_[np.zeros(n), 1.0], bounds=(0, None), method="highs")
        interior = res.status == 0 and np.linalg.matrix_rank(diffs) == n
        out[i] = ("global" if L == m - 1 else "local") if interior else "one-sided", L
    return out


# --------------------------------------------------------------------------- the paper's definitions


@pytest.mark.parametrize("seed, n_dims", [(0, 2), (1, 3), (2, 4)])
def test_classification_equals_brute_force_definition(seed, n_dims):
    X, y = rippled(np.random.default_rng(seed), 80, n_dims)
    report = analyze(X, y, normalize=False, levels=0, compute_depth=False, compute_mds=False)
    got = {m.index: (m.kind, m.L) for m in report.maxima}
    assert got == brute_force_maxima(report.X, report.y)
    assert len(got) >= 3


def test_maximality_needs_n_plus_one_lower_neighbours():
    # 2-D: the centre has two lower nearest neighbours, then a higher one: L = 2 < N + 1
    X = np.array([[0, 0], [1, 0], [-1, 0], [0, 1.5], [3, 3], [-3, 3], [3, -3]], dtype=float)
    y = np.array([1.0, 0, 0, 2, -1, -1, -1])
    res = classify_maxima(X, y)
    assert res.run_length[0] == 2
    assert 0 not in res.index


def test_convexity_local_versus_one_sided_with_direction():
    # centre enclosed by 3 lower neighbours (a triangle around it): local maximum
    tri = np.array([[1, 0], [-0.5, 0.9], [-0.5, -0.9]])
    far = np.array([[5.0, 5.0]])
    X = np.vstack([[0, 0], tri, far])
    y = np.array([1.0, 0, 0, 0, 2.0])
    res = classify_maxima(X, y)
    assert dict(zip(res.index.tolist(), res.kind))[0] == "local"
    # the same 3 neighbours all on one side (x > 0): one-sided, e* = all neighbours behind it
    side = np.array([[1, 0], [0.9, 0.5], [0.9, -0.5]])
    X = np.vstack([[0, 0], side, far])
    res = classify_maxima(X, y)
    k = res.index.tolist().index(0)
    assert res.kind[k] == "one-sided"
    e = res.direction[k]
    assert np.linalg.norm(e) == pytest.approx(1.0)
    assert ((side - X[0]) @ e < 0).all()


def test_non_degeneracy_collinear_neighbours_give_one_sided():
    # 2-D: lower neighbours on both sides along a line (convex, rank 1): not interior
    X = np.array([[0, 0], [1, 0], [-1, 0], [2, 0], [-2.1, 0], [0, 4.0]], dtype=float)
    y = np.array([1.0, 0, 0, -1, -1, 3.0])
    res = classify_maxima(X, y)
    k = res.index.tolist().index(0)
    assert res.L[k] == 4 and res.kind[k] == "one-sided"
    e = res.direction[k]
    assert np.allclose((X[1:5] - X[0]) @ e, 0.0) and np.linalg.norm(e) == pytest.approx(1.0)


def test_global_maximum_has_L_equal_M_minus_1():
    rng = np.random.default_rng(5)
    X = rng.random((60, 2)) * 0.6 + 0.1  # the bowl's top (0.4, 0.4) is inside the cloud
    report = analyze(X, bowl(X), levels=0, compute_mds=False)
    best = report.best
    assert best is not None and best.kind == "global" and best.L == report.n_points - 1
    assert report.best_is_interior
    assert [m.kind for m in report.maxima].count("global") == 1


def test_plateau_and_ties_have_no_maxima():
    rng = np.random.default_rng(6)
    X = rng.random((80, 2))
    y = np.minimum(bowl(X), -0.05)  # flat top over a disc of radius ~0.22
    report = analyze(X, y, levels=0, compute_depth=False, compute_mds=False)
    flat = np.isclose(report.y, -0.05)
    assert flat.sum() >= 5
    assert not any(flat[m.index] for m in report.maxima)
    # a tie within tie_tol of the range is not lower: lifting one plateau point by
    # less than the tolerance leaves it no maximum, by more makes it one
    i = int(np.flatnonzero(flat)[0])
    for lift, expected in ((0.5e-9, False), (1e-3, True)):
        y2 = report.y.copy()
        y2[i] += lift * np.ptp(report.y)
        r2 = analyze(report.X, y2, levels=0, compute_depth=False, compute_mds=False)
        assert (i in {m.index for m in r2.maxima}) is expected


def test_duplicates_are_merged_with_mean_value_and_repeat_noise():
    rng = np.random.default_rng(7)
    X = rng.random((30, 2))
    y = bowl(X)
    reps = np.array([[0.01, -0.01, 0.02], [0.03, -0.03, 0.0]])  # errors of two points, 3 repeats each
    X_all = np.vstack([X, X[[3, 3, 3, 8, 8, 8]]])
    y_all = np.concatenate([y, y[3] + reps[0], y[8] + reps[1]])
    report = analyze(X_all, y_all, levels=0, compute_depth=False, compute_mds=False)
    assert report.n_points == 30
    rows = {tuple(np.round(x, 12)): k for k, x in enumerate(report.X)}
    r3 = rows[tuple(np.round(X[3], 12))]
    assert report.counts[r3] == 4
    assert report.y[r3] == pytest.approx(y[3] + reps[0].sum() / 4)
    # pooled standard deviation of the two groups (y[i] plus its three repeats)
    groups = [np.r_[0.0, reps[0]], np.r_[0.0, reps[1]]]
    pooled = np.sqrt(sum(3 * g.var(ddof=1) for g in groups) / 6)
    assert report.noise.repeat_level == pytest.approx(pooled)
    assert report.noise.n_repeated == 2


def test_minimize_mirrors_maximize_on_minus_y():
    X, y = rippled(np.random.default_rng(8), 70, 2)
    lo = analyze(X, y, maximize=False, levels=10, compute_mds=False)
    hi = analyze(X, -y, maximize=True, levels=10, compute_mds=False)
    assert [(m.index, m.kind, m.L) for m in lo.maxima] == [(m.index, m.kind, m.L) for m in hi.maxima]
    assert [m.value for m in lo.maxima] == pytest.approx([-m.value for m in hi.maxima])
    assert lo.y[lo.best_index] == pytest.approx(y.min())
    for field in ("erm_interior", "erm_one_sided", "exact", "exact_interior"):
        np.testing.assert_array_equal(getattr(lo.persistence, field), getattr(hi.persistence, field))
    assert lo.noise.level == pytest.approx(hi.noise.level)


def test_normalisation_by_bounds_by_data_range_and_raw_units():
    rng = np.random.default_rng(9)
    U = rng.random((70, 2))
    y = np.sin(6 * U).sum(axis=1)
    scale = np.array([1000.0, 1.0])
    X = U * scale  # very different coordinate scales
    kw = dict(levels=0, compute_depth=False, compute_mds=False)

    def key(r):
        return [(m.index, m.kind, m.L) for m in r.maxima]

    by_bounds = analyze(X, y, bounds=[(0, 1000), (0, 1)], **kw)
    assert key(by_bounds) == key(analyze(U, y, normalize=False, **kw))
    by_range = analyze(X, y, **kw)
    span = X.max(axis=0) - X.min(axis=0)
    assert key(by_range) == key(analyze((X - X.min(axis=0)) / span, y, normalize=False, **kw))
    raw = analyze(X, y, normalize=False, **kw)
    assert key(raw) != key(by_bounds)  # raw units: distances dominated by the first coordinate
    assert raw.noise.diameter > 100 and by_bounds.noise.diameter <= np.sqrt(2)
    np.testing.assert_allclose(raw.maxima[0].x, X[raw.maxima[0].index])  # x stays in user units


# --------------------------------------------------------------------------- noise


def test_noise_level_over_close_pairs_matches_brute_force():
    rng = np.random.default_rng(10)
    X = rng.random((200, 2))
    X[100:110] = X[:10] + 1e-3 * rng.standard_normal((10, 2))  # ten close pairs
    y = bowl(X) + 0.05 * rng.standard_normal(200)
    report = analyze(X, y, normalize=False, levels=0, compute_depth=False, compute_mds=False,
                     noise_estimator="close-pairs", noise_scope="global")  # the paper's N_L
    D = squareform(pdist(report.X))
    close = np.triu(D < 0.005 * D.max(), 1)
    diffs = np.abs(report.y[:, None] - report.y[None, :])[close]
    n = report.noise
    assert n.method == "close pairs" and n.n_pairs == close.sum() >= 10
    assert n.diameter == pytest.approx(D.max())
    assert n.level == pytest.approx(diffs.mean())
    assert n.max_discrepancy == pytest.approx(diffs.max())
    assert n.max_discrepancy_percent == pytest.approx(100 * diffs.max() / np.ptp(report.y))


def test_noise_fallback_without_close_pairs_is_stated():
    g = np.linspace(0, 1, 8)
    X = np.array([(a, b) for a in g for b in g])  # a grid: nearest pairs at 1/7 of the side
    y = bowl(X)
    report = analyze(X, y, levels=0, compute_depth=False, compute_mds=False)
    n = report.noise
    assert n.method == "nearest pairs"
    assert "no pair of points is closer than 0.5% of the diameter" in n.note
    assert n.n_pairs == 3 and n.threshold == pytest.approx(1 / 7)
    assert "no pair of points" in report.summary()


@pytest.mark.parametrize("m, n", [(300, 2), (500, 5), (4500, 6)])
def test_diameter_exact_or_bounded_against_brute_force(m, n):
    X = np.random.default_rng(m).standard_normal((m, n))
    true = max(cdist(X[s : s + 500], X).max() for s in range(0, m, 500))
    d = data_diameter(X, rng=np.random.default_rng(0))
    if d.exact:
        assert d.value == pytest.approx(true, rel=1e-12)
        assert m <= 4000
    else:
        assert d.lower <= true * (1 + 1e-12) and true <= d.upper * (1 + 1e-12)
        assert d.value >= 0.95 * true


# --------------------------------------------------------------------------- ERM and persistence


@pytest.mark.parametrize("step", ["normalized", "paper"])
def test_erm_default_alpha_converges_with_very_close_points(step):
    rng = np.random.default_rng(11)
    X = rng.random((120, 2))
    X[60:80] = X[:20] + 1e-7 * rng.standard_normal((20, 2))  # inverse distances ~1e7
    y = bowl(X) + 0.01 * rng.standard_normal(120)
    report = analyze(X, y, levels=12, erm_step=step, compute_depth=False, compute_mds=False,
                     duplicate_tol=1e-12)
    assert report.n_points == 120
    assert report.persistence.erm_converged.all()


def test_erm_iteration_cap_is_flagged(caplog):
    X, y = rippled(np.random.default_rng(12), 80, 2)
    with caplog.at_level(logging.WARNING, logger="tao_opt"):
        report = analyze(X, y, levels=6, erm_step="paper", erm_max_iter=2, compute_depth=False, compute_mds=False)
    conv = report.persistence.erm_converged
    assert conv[0] and not conv[1:].all()  # eps = 0 needs no iteration
    assert "iteration cap" in caplog.text
    assert "WARNING: the ERM hit the iteration cap" in report.summary()


def test_active_set_and_plain_iteration_reach_the_same_counts():
    X, y = rippled(np.random.default_rng(13), 150, 3)
    from tao_opt.topology.erm import default_beta, erm_persistence
    from tao_opt.topology.neighbors import Neighborhoods

    nb = Neighborhoods(X)
    r = float(np.ptp(y))
    grid = np.linspace(0, r / 2, 12)[:-1]
    fast = erm_persistence(y, grid, nb, tie=1e-9 * r, beta=default_beta(r, 150))
    slow = erm_persistence(y, grid, nb, tie=1e-9 * r, beta=1e-4 * default_beta(r, 150), solver="iterate",
                           max_iter=200_000)
    assert slow.converged.all() and fast.converged.all()
    np.testing.assert_array_equal(fast.n_interior, slow.n_interior)
    np.testing.assert_array_equal(fast.n_one_sided, slow.n_one_sided)
    assert fast.n_iter.max() < slow.n_iter[1:].min()
    # the same choice through analyze()
    kw = dict(normalize=False, levels=grid, erm_beta=1e-4 * default_beta(r, 150), erm_max_iter=200_000,
              compute_depth=False, compute_mds=False)
    via = analyze(X, y, erm_solver="iterate", **kw).persistence
    assert via.erm_solver == "iterate" and via.erm_converged.all()
    np.testing.assert_array_equal(via.erm_interior, analyze(X, y, **kw).persistence.erm_interior)


@pytest.mark.parametrize("seed, n_dims", [(0, 1), (1, 2), (2, 3), (3, 5)])
def test_erm_count_of_all_maxima_is_at_least_exact_everywhere(seed, n_dims):
    X, y = rippled(np.random.default_rng(seed), 150, n_dims, noise=0.1)
    # the sparsest allowed graph (most graph maxima: the hardest bound) and the default one
    for graph_k in (n_dims + 1, None):
        p = analyze(X, y, levels=25, graph_k=graph_k, compute_depth=False, compute_mds=False).persistence
        assert (p.erm_interior + p.erm_one_sided >= p.exact).all()
        assert (p.exact_interior <= p.exact).all()
        assert p.exact[-1] == 0 and (np.diff(p.exact) <= 0).all()
        assert graph_k is None or p.exact[0] >= 3


def test_persistence_fields_are_consistent_with_the_curves():
    X, y = rippled(np.random.default_rng(14), 120, 2, noise=0.05)
    report = analyze(X, y, levels=15, compute_mds=False)
    p = report.persistence
    eps = p.eps
    # eps where each eps = 0 maximum disappears (first grid eps without it), on the ERM curve
    alive = [{q.index for q in report.persistent_maxima(e, "erm")} for e in eps]
    for m, death in zip(report.maxima, p.death_eps):
        gone = [e for e, rows in zip(eps, alive) if m.index not in rows]
        assert (np.isnan(death) and not gone) or death == gone[0]
    # exact: p / 2 for graph maxima
    prom = dict(zip(p.peaks.tolist(), p.prominence.tolist()))
    for m, d in zip(report.maxima, p.death_eps_exact):
        assert (np.isnan(d) and m.index not in prom) or d == pytest.approx(prom[m.index] / 2)
    # smallest eps with one interior maximum, and where the last one disappears
    assert p.eps_single_interior_erm == eps[np.flatnonzero(p.erm_interior == 1)[0]]
    assert p.eps_single_interior_exact == eps[np.flatnonzero(p.exact_interior == 1)[0]]
    first_some = np.flatnonzero(p.exact_interior > 0)[0]
    zero = np.flatnonzero((p.exact_interior == 0) & (np.arange(eps.size) > first_some))
    assert p.eps_last_interior_dies_exact == eps[zero[0]]
    assert p.eps[-1] == pytest.approx(np.ptp(report.y) / 2)


def test_hull_cache_is_reused_across_analyses():
    X, y = rippled(np.random.default_rng(15), 100, 3)
    cache = HullCache()
    kw = dict(levels=0, noise_multiples=(2.0,), compute_mds=False)
    first = analyze(X, y, hull_cache=cache, **kw)
    hits, size = cache.hits, len(cache)
    assert size > 0
    second = analyze(X, y, hull_cache=cache, **kw)
    assert cache.hits >= hits + len(first.maxima) and len(cache) == size
    assert json.dumps(second.to_dict()) == json.dumps(first.to_dict())
    with pytest.raises(ValueError, match="hull_cache"):
        analyze(X, y, hull_cache={}, **kw)


def test_neighbor_cache_extends_a_growing_point_set_with_the_same_report():
    from tao_opt.topology.neighbors import NeighborCache

    X, y = rippled(np.random.default_rng(17), 400, 4)
    cache = NeighborCache()
    kw = dict(bounds=[(0, 1)] * 4, levels=0, noise_multiples=(2.0,), compute_mds=False, compute_depth=False)
    analyze(X[:350], y[:350], neighbor_cache=cache, **kw)
    grown = analyze(X, y, neighbor_cache=cache, **kw)
    assert (cache.rebuilt, cache.extended) == (1, 1)
    assert json.dumps(grown.to_dict()) == json.dumps(analyze(X, y, **kw).to_dict())
    analyze(X[::-1], y[::-1], neighbor_cache=cache, **kw)  # not an extension: built afresh
    assert cache.rebuilt == 2
    with pytest.raises(ValueError, match="neighbor_cache"):
        analyze(X, y, neighbor_cache={}, **kw)


# --------------------------------------------------------------------------- report


def test_summary_and_json_round_trip():
    X, y = rippled(np.random.default_rng(16), 60, 3)
    report = analyze(X, y, bounds=[(0, 1)] * 3, levels=8, noise_multiples=(2.0,))
    text = report.summary()
    assert f"{report.n_points} distinct points in 3 dimensions" in text
    assert "Noise level N_L" in text and "Persistence over 8 levels" in text
    data = json.loads(json.dumps(report.to_dict()))
    assert len(data["maxima"]) == len(report.maxima)
    assert data["maxima"][0]["kind"] in ("global", "local", "one-sided")
    assert data["noise"]["level"] == pytest.approx(report.noise.level)
    assert len(data["mds"]["coords"]) == report.n_points
    assert data["depth"] == report.depth and len(data["barrier_vector"]) == 3
    slim = report.to_dict(include_data=False)
    assert "X" not in slim and "coords" not in slim["mds"]
    assert report.mds.coords.shape == (report.n_points, 2)
    assert report.projection.shape == (report.n_points,)


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("X, y, message", [
    ([[0.0, np.nan], [1, 1], [2, 0], [0, 2]], [1, 2, 3, 4], "X must be finite"),
    ([[0.0, 1], [1, 1], [2, 0], [0, 2]], [1, np.inf, 3, 4], "y must be finite"),
    ([[0.0, 1], [1, 1], [2, 0], [0, 2]], [1, 2, 3], "same number of rows"),
    ([[0.0, 1], [1, 1], [2, 0], [0, 2]], [[1, 2, 3, 4]], "y must be one-dimensional"),
    ([[0.0, 1], [1, 1], [2, 0]], [1, 2, 3], "at least N \\+ 2 = 4 distinct points"),
    ([[0.0, 1], [0, 1], [1, 1], [2, 0]], [1, 2, 3, 4], "after merging duplicates"),
    ([["a", "b"]], [1], "X must be numeric"),
    (np.zeros((0, 2)), np.zeros(0), "hold no point"),
    ([[0.0, 1], [1, 1], [2, 0], [0, 2]], np.array([1, 2, 3, 4]) + 1j, "y must be real numbers"),
    ([[0.0, 1], [1, 1], [2, 0], [0, 2]], [True, False, True, False], "y must be numbers, got booleans"),
])
def test_bad_input_raises_value_error_naming_the_argument(X, y, message):
    with pytest.raises(ValueError, match=message):
        analyze(X, y)


def test_bad_options_name_the_option():
    X, y = rippled(np.random.default_rng(17), 20, 2)
    for kw, name in [({"levels": -1}, "levels"), ({"tie_tol": -1.0}, "tie_tol"), ({"erm_alpha": 2.0}, "erm_alpha"),
                     ({"graph_k": 2}, "graph_k"), ({"erm_step": "fast"}, "erm_step"),
                     ({"erm_solver": "newton"}, "erm_solver"),
                     ({"bounds": [(0, 0.5), (0, 1)]}, "X"), ({"noise_multiples": (0,)}, "noise_multiples"),
                     ({"seed": "x"}, "seed"), ({"levels": 2.5}, "levels"), ({"levels": True}, "levels"),
                     ({"noise_multiples": "2"}, "noise_multiples")]:
        with pytest.raises(ValueError, match=name):
            analyze(X, y, **kw)


def test_constant_objective_gives_the_documented_result():
    X = np.random.default_rng(18).random((30, 2))
    report = analyze(X, np.full(30, 2.5), levels=5)
    assert report.maxima == [] and not report.best_is_interior and report.best_kind is None
    assert report.noise.level == 0 and report.noise.max_discrepancy_percent == 0
    assert any("constant" in note for note in report.notes)
    assert (report.persistence.exact == 0).all() and (report.persistence.erm_interior == 0).all()
    json.dumps(report.to_dict())


def test_one_dimensional_input_as_a_flat_array():
    b = np.linspace(-1, 1, 21)
    report = analyze(b, -(b - 0.3) ** 2, levels=5)
    assert report.n_dims == 1 and report.best.kind == "global"
    assert report.maxima[0].x[0] == pytest.approx(0.3)
    assert report.depth == 7 and report.depth_exact  # the 7 samples 0.4, ..., 1.0 above 0.3


def test_unit_coordinates_are_the_coordinates_distances_were_taken_in():
    X, y = rippled(np.random.default_rng(21), 40, 2)
    X = 10.0 * X + 3.0
    by_bounds = analyze(X, y, bounds=[(3, 13), (0, 20)], levels=0)
    np.testing.assert_allclose(by_bounds.unit_coordinates(), (by_bounds.X - [3, 0]) / [10, 20])
    by_range = analyze(X, y, levels=0)
    U = by_range.unit_coordinates()
    np.testing.assert_allclose(U.min(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(U.max(axis=0), 1.0)
    raw = analyze(X, y, normalize=False, levels=0)
    np.testing.assert_array_equal(raw.unit_coordinates(), raw.X)


# --------------------------------------------------------------------------- hostile magnitudes and options


def test_normalize_false_with_huge_coordinates_is_rescaled_not_an_index_error():
    """Coordinates near 1e300 in raw units: the same maxima as the data scaled by an exact power of two."""
    rng = np.random.default_rng(1)
    X = rng.uniform(0, 1, (40, 3))
    y = rng.uniform(-1, 1, 40)
    report = analyze(X * 2.0**997, y, normalize=False, seed=0)
    small = analyze(X, y, normalize=False, seed=0)
    assert [m.index for m in report.maxima] == [m.index for m in small.maxima]
    assert report.noise.diameter == pytest.approx(small.noise.diameter * 2.0**997)
    assert np.array_equal(report.X, X * 2.0**997)
    one_d = analyze(np.linspace(0, 1, 50) * 1e308, np.sin(np.linspace(0, 6, 50)), normalize=False)
    assert np.isfinite(one_d.noise.diameter) and len(one_d.maxima) >= 1


def test_repeats_of_huge_values_merge_without_overflow():
    """Two repeats at y = 1e308 stay 1e308 (the mean of huge values does not overflow)."""
    rng = np.random.default_rng(1)
    X = rng.uniform(0, 1, (30, 2))
    y = -((X - 0.5) ** 2).sum(axis=1) * 1e307 + 1e308
    X = np.vstack([X, X[:1]])
    y = np.r_[y, y[0]]
    y[[0, -1]] = 1e308
    report = analyze(X, y)
    assert np.isfinite(report.y).all() and report.y.max() == 1e308
    assert report.counts[0] == 2 and len(report.maxima) >= 1
    assert np.isfinite(report.persistence.eps).all() and np.isfinite(report.noise.level)


def test_huge_objective_values_give_figures_in_the_users_units():
    rng = np.random.default_rng(3)
    X = rng.uniform(0, 1, (40, 2))
    y = np.sin(5 * X).sum(axis=1)
    big = analyze(X, y * 2.0**1000, noise_multiples=(2.0,))
    ref = analyze(X, y, noise_multiples=(2.0,))
    assert [m.index for m in big.maxima] == [m.index for m in ref.maxima]
    assert big.noise.level == ref.noise.level * 2.0**1000
    assert np.array_equal(big.persistence.eps, ref.persistence.eps * 2.0**1000)
    assert big.persistence.at_noise[2.0].exact == ref.persistence.at_noise[2.0].exact
    eps = float(ref.persistence.eps[3])
    assert [m.index for m in big.persistent_maxima(eps * 2.0**1000, "erm")] == [
        m.index for m in ref.persistent_maxima(eps, "erm")]


def test_values_whose_range_overflows_are_refused_naming_y():
    X = np.random.default_rng(0).uniform(0, 1, (10, 2))
    y = np.r_[-1.7e308, 1.7e308, np.zeros(8)]
    with pytest.raises(ValueError, match="y spans more than float64"):
        analyze(X, y)


@pytest.mark.parametrize("option", [{"maximize": "yes"}, {"normalize": 1}, {"compute_depth": "no"}])
def test_flags_must_be_booleans(option):
    X = np.random.default_rng(0).uniform(0, 1, (10, 2))
    with pytest.raises(TypeError, match=next(iter(option))):
        analyze(X, X[:, 0], **option)


def test_scalar_noise_multiples_is_refused():
    X = np.random.default_rng(0).uniform(0, 1, (10, 2))
    with pytest.raises(ValueError, match="noise_multiples must be a sequence"):
        analyze(X, X[:, 0], noise_multiples=2.0)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda X: analyze(X, [10**400] + [1.0] * 29), "y must be finite, got a number too large"),
        (lambda X: analyze([[10**400, 1.0]] + X.tolist()[1:], X.sum(1)), "X must be finite, got a number too large"),
        (lambda X: analyze(X, X.sum(1), noise_level=10**400), "noise_level must be a finite number"),
        (lambda X: analyze(X, X.sum(1), erm_beta=10**400), "erm_beta must be a finite number"),
        (lambda X: analyze(X, X.sum(1), levels=[0.0, 10**400]), "levels must be an integer or a sequence"),
    ],
)
def test_ints_too_large_for_a_float_are_value_errors_naming_the_argument(call, match):
    X = np.random.default_rng(0).uniform(size=(30, 2))
    with pytest.raises(ValueError, match=match):
        call(X)
