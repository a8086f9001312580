"""The degeneracy tolerance of the maxima test (Properties 2 and 3): one rule in every dimension."""

from __future__ import annotations

import numpy as np
import pytest

from tao_opt.topology.maxima import classify_maxima, degeneracy_tol, hull_test


def test_collinear_points_in_the_plane_are_no_interior_maximum():
    rng = np.random.default_rng(9)
    t = rng.random(10)
    X = np.c_[t, 0.3 * t + 0.1]  # on a line: rank 1 up to rounding (second singular value ~1e-15)
    J = rng.random(10)
    res = classify_maxima(X, J)
    assert 5 in res.index.tolist()
    assert res.L[res.index.tolist().index(5)] == 3
    assert res.n_interior == 0
    assert set(res.kind) == {"one-sided"}


@pytest.mark.parametrize("n_dims", [3, 4])
def test_flat_neighbourhoods_are_rank_deficient_in_higher_dimensions(n_dims):
    rng = np.random.default_rng(3)
    A = rng.standard_normal((n_dims - 1, n_dims))
    D = rng.standard_normal((12, n_dims - 1)) @ A  # rows in a hyperplane, rounding off it
    test = hull_test(D)
    assert test.rank == n_dims - 1 and not test.interior


@pytest.mark.parametrize("d", [1e-12, 3e-12, 1e-11, 1e-10, 1e-9, 3e-9, 1e-8])
def test_angular_shortcut_and_lp_agree_near_degeneracy(d):
    D2 = np.array([(1.0, 0.0), (-1.0, d), (0.0, 1.0)])
    D3 = np.c_[D2, np.zeros(3)]  # the same question, answered by the LP
    lifted = np.c_[D2, np.zeros(3)] @ np.linalg.qr(np.random.default_rng(0).standard_normal((3, 3)))[0]
    answers = {hull_test(D2).convex, hull_test(D3).convex, hull_test(lifted).convex}
    # the origin is d/2 outside the hull: inside the tolerance, so all call it convex
    assert answers == {True}
    assert d / 2 < degeneracy_tol(3, 3)


@pytest.mark.parametrize("d", [1e-7, 1e-5, 1e-2])
def test_angular_shortcut_and_lp_agree_beyond_the_tolerance(d):
    D2 = np.array([(1.0, 0.0), (-1.0, d), (0.0, 1.0)])
    t2, t3 = hull_test(D2), hull_test(np.c_[D2, np.zeros(3)])
    assert not t2.convex and not t3.convex
    for t, D in ((t2, D2), (t3, np.c_[D2, np.zeros(3)])):
        assert (D @ t.direction < 0).all()


def test_tolerance_is_relative_to_the_scale():
    D = np.array([(1.0, 0.0), (-1.0, 1e-9), (0.0, 1.0)])
    for s in (1e-200, 1e-6, 1.0, 1e6, 1e200):
        assert hull_test(D * s).convex and hull_test(D * s).rank == 2


def test_neighbourhood_of_exact_duplicates_only_is_not_interior():
    test = hull_test(np.zeros((3, 2)))
    assert test.convex and test.rank == 0 and not test.interior
    assert np.linalg.norm(test.direction) == pytest.approx(1.0)


@pytest.mark.parametrize("scale", [1e-150, 1.0, 1e150])
def test_classification_is_scale_invariant(scale):
    rng = np.random.default_rng(2)
    U = rng.uniform(-1, 1, (30, 2))
    J = -np.linalg.norm(U, axis=1) + 0.3 * np.sin(9 * U[:, 0])
    ref, res = classify_maxima(U, J), classify_maxima(U * scale, J)
    assert res.index.tolist() == ref.index.tolist() and res.kind == ref.kind
    assert res.kind[0] == "global"
