"""The local noise level and the single-basin test (tao_opt.topology.basin)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tao_opt.topology.basin import elite_indices, local_noise_level, quadratic_basin, widening_basin
from tao_opt.topology.duplicates import merge_duplicates


def level_of(sd: float) -> float:
    return 2.0 * sd / math.sqrt(math.pi)


def bowl(U, centre=0.5):
    return 1.0 - np.sum((U - centre) ** 2, axis=1)


def two_peaks(U):
    a = np.exp(-np.sum((U - 0.3) ** 2, axis=1) / 0.01)
    b = 0.95 * np.exp(-np.sum((U - 0.7) ** 2, axis=1) / 0.01)
    return np.maximum(a, b)


def test_elite_is_the_best_rows_best_first():
    J = np.array([0.1, 0.9, 0.5, 0.9, 0.7])
    assert elite_indices(J, 3).tolist() == [1, 3, 4]
    assert elite_indices(J, 10).size == 5


@pytest.mark.parametrize("seed", range(4))
def test_level_from_repeats_among_the_elite_is_the_local_noise(seed):
    """Heteroscedastic noise: sd 0.002 at the optimum, 0.3 in the corners; the repeats at the
    elite measure the noise there."""
    rng = np.random.default_rng(seed)
    U = np.vstack([rng.random((150, 3)), np.clip(0.5 + 0.05 * rng.standard_normal((150, 3)), 0, 1)])  # GA-like
    sd = 0.002 + 0.4 * np.sum((U - 0.5) ** 2, axis=1)
    elite_rows = np.argsort(-bowl(U))[:8]
    U = np.vstack([U, np.repeat(U[elite_rows], 2, axis=0)])
    sd = np.append(sd, np.repeat(sd[elite_rows], 2))
    y = bowl(U) + sd * rng.standard_normal(len(U))
    m = merge_duplicates(U, y)
    local = local_noise_level(m.X, m.y, m.counts, m.spread, elite_indices(m.y, 20))
    assert local.method == "repeats near the best" and local.dof >= 2
    truth = level_of(float(np.median(sd[elite_rows])))
    assert truth / 2 <= local.level <= 2 * truth


def test_exact_repeats_mean_noise_free():
    rng = np.random.default_rng(1)
    U = rng.random((50, 2))
    U = np.vstack([U, U[:3]])
    y = bowl(U)
    m = merge_duplicates(U, y)
    local = local_noise_level(m.X, m.y, m.counts, m.spread, elite_indices(m.y, 15))
    assert local.deterministic and local.level == 0.0 and local.method == "exact repeats"


def test_no_close_pairs_and_no_repeats_give_no_local_level():
    rng = np.random.default_rng(2)
    U = rng.random((40, 2))  # sparse: no pair within 0.5 % of the extent
    local = local_noise_level(U, bowl(U), np.ones(40, int), np.zeros(40), elite_indices(bowl(U), 15))
    assert local.level is None and local.method == "none"


@pytest.mark.parametrize("seed", range(3))
def test_quadratic_basin_fits_a_noisy_bowl_and_not_two_peaks(seed):
    rng = np.random.default_rng(seed)
    U = rng.random((400, 2))
    sd = 0.01
    y = bowl(U) + sd * rng.standard_normal(400)
    fit = quadratic_basin(U, y, elite_indices(y, 60), level_of(sd))
    assert fit.fits and fit.concave and fit.optimum_inside and fit.model == "full quadratic"
    assert np.allclose(fit.optimum, 0.5, atol=0.05)
    assert 0.7 < fit.ratio < 1.4
    z = two_peaks(U) + 0.001 * rng.standard_normal(400)
    split = quadratic_basin(U, z, elite_indices(z, 60), level_of(0.001))
    assert not split.fits and not split.smooth


def test_quadratic_basin_on_noise_free_data_uses_a_relative_tolerance():
    rng = np.random.default_rng(5)
    U = rng.random((200, 3))
    y = bowl(U)
    assert quadratic_basin(U, y, elite_indices(y, 40), 0.0).fits
    y4 = 1.0 - np.sum((U - 0.5) ** 4, axis=1) * 50  # quartic: not a quadratic within 1e-3 of its range
    assert not quadratic_basin(U, y4, elite_indices(y4, 40), 0.0).smooth


def test_optimum_outside_the_best_points_is_no_basin_but_can_be_smooth():
    rng = np.random.default_rng(6)
    U = rng.random((300, 2)) * 0.5  # the data stops short of the bowl's centre at 0.8
    y = bowl(U, centre=0.8) + 0.001 * rng.standard_normal(300)
    fit = quadratic_basin(U, y, elite_indices(y, 60), level_of(0.001))
    assert fit.smooth and not fit.optimum_inside and not fit.fits


def test_too_few_points_never_fit():
    U = np.random.default_rng(7).random((5, 2))
    fit = quadratic_basin(U, bowl(U), np.arange(5), 0.01)
    assert not fit.fits and math.isnan(fit.rms)


def test_noise_that_drowns_the_basin_does_not_locate_its_maximum():
    """Severe multiplicative noise (f exp(Z)): a quadratic 'fits within the noise' because the
    noise is all there is; the location test refuses the single-basin verdict."""
    rng = np.random.default_rng(8)
    U = rng.random((120, 5))
    f = 1.0 + 4.0 * np.sum((U - 0.5) ** 2, axis=1)
    y = -(f * np.exp(rng.standard_normal(120)))  # maximise -f
    e = elite_indices(y, 60)
    sd = float(np.std(y[e]))
    fit = quadratic_basin(U, y, e, level_of(sd))
    assert not fit.located and not fit.fits
    calm = -(f * np.exp(0.01 * rng.standard_normal(120)))
    e = elite_indices(calm, 60)
    fit = quadratic_basin(U, calm, e, level_of(0.01 * 1.5))
    assert fit.located


def test_a_ridge_flat_within_the_noise_in_one_direction_is_located_in_value():
    """Curved across, flat along (the rotor's FM in one twist direction): the Hessian is not
    negative definite, but the flat direction costs no value, so the basin is located."""
    rng = np.random.default_rng(11)
    U = np.column_stack([0.5 + 0.08 * rng.standard_normal(120), rng.random(120)])
    y = 1.0 - 30.0 * (U[:, 0] - 0.5) ** 2 + 0.005 * rng.standard_normal(120)
    fit = quadratic_basin(U, y, elite_indices(y, 120), level_of(0.005))
    assert fit.fits and fit.flat_dims == 1 and fit.smooth
    assert abs(fit.optimum[0] - 0.5) < 0.02
    # a ridge rising along its length by 6 N_L across the data: the optimum lies off the data,
    # however flat the curvature
    for seed in range(10):
        rng = np.random.default_rng(100 + seed)
        V = np.column_stack([0.5 + 0.08 * rng.standard_normal(120), 0.6 * rng.random(120)])
        rising = 1.0 - 30.0 * (V[:, 0] - 0.5) ** 2 + 10 * level_of(0.005) * V[:, 1]
        rising = rising + 0.005 * rng.standard_normal(120)
        assert not quadratic_basin(V, rising, elite_indices(rising, 120), level_of(0.005)).fits


def test_pure_noise_is_no_basin_however_its_fit_bends():
    """A flat landscape with noise: the eigen-directions of the fitted Hessian are picked from the
    noise, so only a bend beyond the sampling error of every direction counts as curvature."""
    fits = 0
    for seed in range(100):
        rng = np.random.default_rng(seed)
        U = 0.5 + 0.1 * rng.standard_normal((100, 4))
        y = rng.standard_normal(100)
        fits += quadratic_basin(U, y, elite_indices(y, 100), level_of(1.0)).fits
    assert fits <= 2


def test_a_converged_elite_is_widened_until_the_basin_shows():
    """Fifty best points within the noise of each other at the top of a bowl: the fit on them is
    flat every way, a fit on four times as many shows the bowl."""
    rng = np.random.default_rng(12)
    U = np.vstack([0.5 + 0.01 * rng.standard_normal((60, 2)), 0.5 + 0.15 * rng.standard_normal((300, 2))])
    y = bowl(U) + 0.004 * rng.standard_normal(len(U))
    narrow = quadratic_basin(U, y, elite_indices(y, 50), level_of(0.004))
    assert narrow.flat_dims == 2 and not narrow.fits
    wide = widening_basin(U, y, 50, level_of(0.004))
    assert wide.n_points > 50 and wide.fits
    assert np.allclose(wide.optimum, 0.5, atol=0.03)


#: An elite packed tightly along 3 of 5 directions (sd 0.01) and loosely along 2 (0.06), in a wider cloud (0.12).
PACKED_SD = np.array([0.01, 0.01, 0.01, 0.06, 0.06])


def _packed_cloud(rng, centres_and_counts, n=5):
    parts = [c + PACKED_SD * rng.standard_normal((k, n)) for c, k in centres_and_counts]
    return np.vstack(parts + [0.5 + 0.12 * rng.standard_normal((400, n))])


def test_an_elite_packed_along_some_directions_is_widened_until_its_maximum_is_located():
    """A bowl in 5-D, noise sd 0.002: the 60 best points resolve the curvature along the 2 loose
    directions only, so the fit is within the noise but its maximum is not located; before 0025
    the test failed there in 10 of 10 seeds. A fit on 2 or 4 times as many points locates it."""
    for seed in range(10):
        rng = np.random.default_rng(seed)
        U = _packed_cloud(rng, [(np.full(5, 0.5), 150)])
        y = 1.0 - 4.0 * np.sum((U - 0.5) ** 2, axis=1) + 0.002 * rng.standard_normal(len(U))
        narrow = quadratic_basin(U, y, elite_indices(y, 60), level_of(0.002), 5)
        assert narrow.smooth and not narrow.fits and 0 < narrow.flat_dims < 5
        wide = widening_basin(U, y, 60, level_of(0.002), 5)
        assert wide.fits and wide.n_points in (120, 240)
        assert np.all(np.abs(wide.optimum - 0.5) < 0.03)


def test_widening_a_partly_flat_fit_never_joins_two_peaks():
    """Two peaks 0.24 apart (heights 1 and 0.99, width 0.1), each with a packed cloud: a wider elite
    holds both, and no wider fit passes (20 of 20 seeds), whatever the first fit says."""
    c1, c2 = np.full(5, 0.5), np.full(5, 0.5)
    c1[0], c2[0] = 0.38, 0.62
    for seed in range(20):
        rng = np.random.default_rng(seed)
        U = _packed_cloud(rng, [(c1, 150), (c2, 60)])
        f = np.maximum(np.exp(-np.sum((U - c1) ** 2, 1) / 0.02), 0.99 * np.exp(-np.sum((U - c2) ** 2, 1) / 0.02))
        y = f + 0.002 * rng.standard_normal(len(U))
        assert widening_basin(U, y, 60, level_of(0.002), 5).n_points == 60


def test_pure_noise_is_no_basin_however_far_the_elite_is_widened():
    """A flat landscape with noise, 400 points in 4-D: the widened fits call it one basin in at most
    2 of 100 samples (measured: 0 of 200 in 2-, 4- and 5-D, 0 of 60 in 10-D)."""
    fits = 0
    for seed in range(100):
        rng = np.random.default_rng(seed)
        U = 0.5 + 0.1 * rng.standard_normal((400, 4))
        y = rng.standard_normal(400)
        fits += widening_basin(U, y, 50, level_of(1.0), 5).fits
    assert fits <= 2


@pytest.mark.parametrize("seed", range(6))
def test_repeats_at_the_best_point_measure_the_noise_there_where_it_grows_away(seed):
    """Noise growing with the distance from the optimum (sd 0.002 at the best point, 4 to 20
    times that at its repeated neighbours): the best point's own 5 degrees of freedom give the
    level, within a factor 2 of the truth there; pooling the neighbours overstated it 4 times and
    more (the level before 0019)."""
    rng = np.random.default_rng(13 + seed)
    U = np.clip(0.5 + 0.1 * rng.standard_normal((200, 2)), 0, 1)
    U[0] = 0.5
    sd = 0.002 + 0.15 * np.linalg.norm(U - 0.5, axis=1)
    order = np.argsort(np.linalg.norm(U - 0.5, axis=1))
    rep = np.concatenate([np.repeat(order[:1], 5), np.repeat(order[1:6], 2), np.repeat(order[20:30], 2)])
    U2 = np.vstack([U, U[rep]])
    sd2 = np.append(sd, sd[rep])
    y = bowl(U2) + sd2 * rng.standard_normal(len(U2))
    y[np.all(U2 == 0.5, axis=1)] += 0.1  # the best point is the best by its mean (its spread unchanged)
    m = merge_duplicates(U2, y)
    elite = elite_indices(m.y, 30)
    assert np.allclose(m.X[elite[0]], 0.5)
    local = local_noise_level(m.X, m.y, m.counts, m.spread, elite)
    assert local.method == "repeats at the best point" and local.dof == 5
    assert level_of(0.002) / 2 <= local.level <= 2 * level_of(0.002)
    # the basin test's residuals are over the elite: its pooled level holds every repeat there
    assert local.elite_dof >= 10 and local.elite_level > local.level
    # with its repeats gone the neighbours' repeats decide, nearest first (5 dof)
    keep = np.ones(len(U2), bool)
    keep[len(U) : len(U) + 5] = False
    m = merge_duplicates(U2[keep], y[keep])
    local = local_noise_level(m.X, m.y, m.counts, m.spread, elite_indices(m.y, 30))
    assert local.method == "repeats near the best" and local.dof >= 5
    assert local.level < 2 * level_of(float(sd[order[1:6]].max()))


def test_metric_persistence_needs_a_fitted_model_and_keeps_every_value():
    """No model (too few points): no metric and no count. A fitted model maps all the data: the diagram
    has the values' range as the top prominence, as the normalised graph's does."""
    from tao_opt.topology.basin import metric_persistence

    rng = np.random.default_rng(0)
    U = rng.random((4, 2))
    few = quadratic_basin(U, bowl(U), elite_indices(bowl(U), 4), 0.01)
    assert few.metric is None and metric_persistence(few, U, bowl(U), 24) is None
    U = rng.random((200, 2))
    J = bowl(U) + 0.001 * rng.standard_normal(200)
    fit = quadratic_basin(U, J, elite_indices(J, 60), level_of(0.001))
    diagram = metric_persistence(fit, U, J, 24)
    assert fit.fits and diagram is not None
    assert diagram.prominence[0] == pytest.approx(np.ptp(J))
    assert int(diagram.peaks[0]) == int(np.argmax(J))
