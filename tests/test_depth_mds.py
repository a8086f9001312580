"""Halfspace depth (tao_opt.topology.depth) and classical MDS (tao_opt.topology.mds)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull
from scipy.spatial.distance import pdist, squareform

from tao_opt.topology.depth import halfspace_depth, project_on
from tao_opt.topology.mds import classical_mds, mds_from_distances


def brute_force_depth(X: np.ndarray, index: int, n_angles: int = 0) -> int:
    """Exact depth: the count is piecewise constant in u; try every critical direction +- a nudge.

    In 1-D: both sides. In 2-D: the minimum is attained on an open arc between
    angles orthogonal to some z - x; every arc midpoint is tried.
    """
    D = np.delete(X - X[index], index, axis=0)
    if X.shape[1] == 1:
        return int(min((D[:, 0] >= 0).sum(), (D[:, 0] <= 0).sum()))
    phi = np.arctan2(D[:, 1], D[:, 0])
    crit = np.sort(np.mod(np.concatenate([phi + np.pi / 2, phi - np.pi / 2]), 2 * np.pi))
    mids = np.append((crit[:-1] + crit[1:]) / 2, (crit[-1] + crit[0] + 2 * np.pi) / 2)
    U = np.stack([np.cos(mids), np.sin(mids)], axis=1)
    return int(((D @ U.T) >= 0).sum(axis=0).min())


@pytest.mark.parametrize("seed", range(4))
def test_depth_exact_in_1d_and_2d_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    for n_dims in (1, 2):
        X = rng.random((40, n_dims))
        for index in rng.choice(40, size=6, replace=False):
            res = halfspace_depth(X, int(index))
            assert res.exact
            assert res.depth == brute_force_depth(X, int(index))
            # the reported normal realises the count
            D = np.delete(X - X[index], index, axis=0)
            assert int((D @ res.normal >= 0).sum()) == res.depth
            assert np.linalg.norm(res.normal) == pytest.approx(1.0)


def test_depth_of_the_centre_of_a_symmetric_2d_cloud_is_half():
    angles = np.arange(12) * 2 * np.pi / 12 + 0.1
    X = np.vstack([[0.0, 0.0], np.stack([np.cos(angles), np.sin(angles)], axis=1)])
    # any closed halfplane through the centre holds 6 of the 12 ring points (no point on its line)
    assert halfspace_depth(X, 0).depth == 6


@pytest.mark.parametrize("n_dims", [2, 3])
def test_depth_zero_exactly_on_hull_vertices(n_dims):
    rng = np.random.default_rng(n_dims)
    X = rng.random((60, n_dims))
    vertices = set(ConvexHull(X).vertices.tolist())
    for index in range(60):
        res = halfspace_depth(X, index, rng=np.random.default_rng(0))
        if index in vertices:
            assert res.depth == 0 and res.exact
        else:
            assert res.depth >= 1


def test_depth_search_3d_is_at_most_a_fine_direction_scan_and_near_it():
    rng = np.random.default_rng(7)
    X = rng.standard_normal((150, 3))
    index = int(np.argmin(np.linalg.norm(X, axis=1)))  # a deep point
    res = halfspace_depth(X, index, rng=np.random.default_rng(1))
    D = np.delete(X - X[index], index, axis=0)
    U = rng.standard_normal((200_000, 3))
    scan = min(int((D @ U[s : s + 20_000].T >= 0).sum(axis=0).min()) for s in range(0, len(U), 20_000))
    assert int((D @ res.normal >= 0).sum()) == res.depth  # the count is honest
    assert not res.exact
    # the search (1,000 directions + refinement) is within 10 % of 200,000 random directions
    assert res.depth <= scan + max(2, 0.1 * scan)
    assert res.depth > 20  # a deep point of 150: the search does not invent a shallow halfspace


def test_project_on_gives_signed_distances_from_the_point():
    X = np.array([[0.0, 0.0], [1.0, 2.0], [-3.0, 1.0]])
    np.testing.assert_allclose(project_on(X, 1, np.array([0.0, 1.0])), [-2.0, 0.0, -1.0])


def _pairwise(a: np.ndarray) -> np.ndarray:
    return pdist(a)


def test_mds_recovers_a_planar_configuration_up_to_rotation():
    rng = np.random.default_rng(3)
    P = rng.random((50, 2)) * [3.0, 1.0]
    Q, _ = np.linalg.qr(rng.standard_normal((5, 5)))
    X = np.hstack([P, np.zeros((50, 3))]) @ Q.T + 4.0  # the plane rotated into 5-D and shifted
    res = classical_mds(X, 2)
    np.testing.assert_allclose(_pairwise(res.coords), _pairwise(P), atol=1e-10)
    assert res.explained == pytest.approx(1.0)
    assert res.negative_fraction < 1e-12
    # the first axis is the long one (largest eigenvalue first)
    assert res.eigenvalues[0] > res.eigenvalues[1] > 0


def test_mds_from_coordinates_equals_torgerson_on_the_distance_matrix():
    rng = np.random.default_rng(4)
    X = rng.random((80, 6))
    gram = classical_mds(X, 3)
    full = mds_from_distances(squareform(pdist(X)), 3)
    np.testing.assert_allclose(gram.eigenvalues, full.eigenvalues, rtol=1e-9)
    np.testing.assert_allclose(np.abs(gram.coords), np.abs(full.coords), atol=1e-9)
    np.testing.assert_allclose(gram.coords, full.coords, atol=1e-9)  # same orientation rule


def test_mds_of_non_euclidean_distances_clips_negative_eigenvalues_and_reports_them():
    # four points at mutual distance 1 except one pair at 1.9: violates no triangle
    # inequality but is not Euclidean in any dimension (B has a negative eigenvalue)
    D = np.ones((4, 4)) - np.eye(4)
    D[0, 1] = D[1, 0] = 1.9
    res = mds_from_distances(D, 3)
    sq = D**2
    C = np.eye(4) - 1 / 4
    lam = np.linalg.eigvalsh(-0.5 * C @ sq @ C)
    assert lam.min() < -1e-3
    expected = -lam[lam < 0].sum() / np.abs(lam).sum()
    assert res.negative_fraction == pytest.approx(expected)
    assert (res.eigenvalues >= 0).all()
    assert np.isfinite(res.coords).all()
    # components of non-positive eigenvalues carry zero coordinates
    assert np.allclose(res.coords[:, res.eigenvalues == 0], 0.0)


def test_mds_of_data_with_fewer_dimensions_than_components_pads_with_zeros():
    X = np.linspace(0, 1, 7)[:, None]
    res = classical_mds(X, 2)
    np.testing.assert_allclose(np.abs(res.coords[:, 0]), np.abs(X[:, 0] - 0.5), atol=1e-12)
    np.testing.assert_allclose(res.coords[:, 1], 0.0)


@pytest.mark.parametrize("bad, message", [
    (np.zeros((0, 2)), "X must be a non-empty"),
    (np.array([[0.0, np.nan]]), "X must be finite"),
])
def test_mds_rejects_bad_points(bad, message):
    with pytest.raises(ValueError, match=message):
        classical_mds(bad, 2)


def test_mds_rejects_bad_arguments():
    with pytest.raises(ValueError, match="n_components"):
        classical_mds(np.eye(3), 0)
    with pytest.raises(ValueError, match="symmetric"):
        mds_from_distances(np.array([[0.0, 1.0], [2.0, 0.0]]), 2)
    with pytest.raises(ValueError, match="square"):
        mds_from_distances(np.ones((2, 3)), 2)


def test_a_hint_direction_bounds_the_search_result():
    from tao_opt.topology.depth import halfspace_depth

    rng = np.random.default_rng(5)
    X = rng.random((400, 6))
    full = halfspace_depth(X, 0, rng=np.random.default_rng(1))
    warm = halfspace_depth(X, 0, rng=np.random.default_rng(2), n_directions=20, hints=full.normal, n_refine=0)
    assert warm.depth <= full.depth  # the hint is one of the candidates: never worse than it
    cold = halfspace_depth(X, 0, rng=np.random.default_rng(2), n_directions=20, n_refine=0)
    assert cold.depth >= warm.depth
