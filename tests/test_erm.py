"""The ERM (tao_opt.topology.erm): the printed iteration, the fixed points, bounded work on hostile input."""

from __future__ import annotations

import time

import numpy as np
import pytest

from tao_opt import analyze
from tao_opt.topology.erm import erm_persistence, erm_solve, erm_solve_many, neighborhood_operator
from tao_opt.topology.neighbors import Neighborhoods

from paper_1d import paper_data


def printed_iteration(X, J, eps, beta, max_iter=100_000):
    """The paper's ERM, transcribed from its printed formula, with nothing from tao_opt.

    Neighbours: the N + 1 nearest of each point (brute force). The default
    alpha (N + 1) / (2 max_m sum_k 1/d_mk) keeps every step factor <= 1/2.
    Step: j^m <- clip(j^m + alpha / (N + 1) * sum_k (j^k - j^m) / d_mk,
    J^m - eps, J^m + eps), all points at once; stop when sum |j_n - j_{n-1}| <= beta.
    """
    M, N = X.shape
    d = np.sqrt(((X[:, None, :] - X[None, :, :]) ** 2).sum(-1))
    np.fill_diagonal(d, np.inf)
    nbrs = np.argsort(d, axis=1, kind="stable")[:, : N + 1]
    dist = np.take_along_axis(d, nbrs, 1)
    alpha = (N + 1) / (2 * (1 / dist).sum(1).max())
    j = J.astype(float).copy()
    for n in range(1, max_iter + 1):
        new = np.empty(M)
        for m in range(M):
            s = sum((j[k] - j[m]) / dist[m, i] for i, k in enumerate(nbrs[m]))
            new[m] = min(max(j[m] + alpha / (N + 1) * s, J[m] - eps), J[m] + eps)
        change = np.abs(new - j).sum()
        j = new
        if change <= beta:
            return j, n
    return j, max_iter


@pytest.mark.parametrize("n_dims, eps", [(1, 0.2), (2, 0.1), (2, 0.4), (3, 0.3)])
def test_paper_rule_is_the_printed_iteration(n_dims, eps):
    rng = np.random.default_rng(n_dims)
    X = rng.random((25, n_dims))
    J = np.sin(6 * X).sum(1) + 0.1 * rng.standard_normal(25)
    beta = 1e-6
    j_ref, n_ref = printed_iteration(X, J, eps, beta)
    op = neighborhood_operator(Neighborhoods(X), step="paper")
    sol = erm_solve(J, eps, op, beta=beta, max_iter=100_000, solver="iterate", finish=False)
    assert sol.converged and sol.n_iter == n_ref > 10
    np.testing.assert_allclose(sol.j, j_ref, rtol=0, atol=1e-10)
    # finished at the fixed point: one printed step from there moves j by (almost) nothing
    fixed = erm_solve(J, eps, op, beta=beta, max_iter=100_000, solver="iterate")
    assert fixed.residual <= sol.residual
    assert np.abs(fixed.j - sol.j).max() < 1e-3


def test_iterate_and_active_set_agree_on_the_1d_example():
    b, J = paper_data(1)
    kw = dict(bounds=[(-3, 3)], levels=50, compute_depth=False, compute_mds=False)
    a = analyze(b, J, **kw).persistence
    i = analyze(b, J, erm_solver="iterate", **kw).persistence
    agree = (a.erm_interior == i.erm_interior) & (a.erm_one_sided == i.erm_one_sided)
    assert agree.sum() >= 48
    assert i.erm_converged.all()


def test_normalised_and_paper_fixed_points_differ():
    # symmetrising the graph changes the fixed-point equations: the two rules do not share solutions
    b, J = paper_data(1)
    U = ((b + 3) / 6)[:, None]
    nb = Neighborhoods(U, base_k=24)
    eps = 0.3
    beta = 1e-10
    jn = erm_solve(J, eps, neighborhood_operator(nb), beta=beta).j
    jp = erm_solve(J, eps, neighborhood_operator(nb, step="paper"), beta=beta, max_iter=200_000).j
    assert np.abs(jn - jp).max() > 0.05


def test_paper_rule_finish_reaches_the_counts_of_a_much_tighter_beta():
    b, J = paper_data(3)
    kw = dict(bounds=[(-3, 3)], levels=50, erm_step="paper", erm_max_iter=10**6, compute_depth=False,
              compute_mds=False)
    r = (J.max() - J.min()) * np.sqrt(J.size)
    loose = analyze(b, J, erm_beta=1e-6 * r, **kw).persistence
    tight = analyze(b, J, erm_beta=1e-12 * r, **kw).persistence
    assert np.array_equal(loose.erm_interior, tight.erm_interior)
    assert np.array_equal(loose.erm_one_sided, tight.erm_one_sided)
    assert loose.erm_iterations.max() < tight.erm_iterations.max() / 2


def test_batched_levels_equal_single_solves():
    rng = np.random.default_rng(4)
    X = rng.random((40, 2))
    J = np.cos(5 * X).sum(1)
    for step in ("normalized", "paper"):
        op = neighborhood_operator(Neighborhoods(X), step=step)
        eps = np.array([0.0, 0.05, 0.2, 0.6])
        many = erm_solve_many(J, eps, op, beta=1e-8, solver="iterate")
        for e, sol in zip(eps, many):
            one = erm_solve(J, float(e), op, beta=1e-8, solver="iterate")
            np.testing.assert_allclose(sol.j, one.j, atol=1e-12)
            assert sol.n_iter == one.n_iter


@pytest.mark.parametrize("step", ["normalized", "paper"])
@pytest.mark.parametrize("scale", [1e-300, 1e200, 1e300])
def test_huge_and_tiny_values_give_the_same_counts(step, scale):
    rng = np.random.default_rng(1)
    X = rng.uniform(0, 1, (40, 3))
    y = rng.uniform(-1, 1, 40)
    nb = Neighborhoods(X)
    eps = np.linspace(0, 1, 8)
    t = time.perf_counter()
    ref = erm_persistence(y, eps, nb, tie=1e-9 * np.ptp(y), beta=1e-5 * np.ptp(y), step=step)
    big = erm_persistence(y * scale, eps * scale, nb, tie=1e-9 * np.ptp(y) * scale, beta=1e-5 * np.ptp(y) * scale,
                          step=step)
    assert time.perf_counter() - t < 120  # a guard against hangs
    assert np.array_equal(big.n_interior, ref.n_interior) and np.array_equal(big.n_one_sided, ref.n_one_sided)
    assert big.converged.all() == ref.converged.all()


def test_analyze_on_values_near_1e300_finishes():
    rng = np.random.default_rng(1)
    X = rng.uniform(0, 1, (40, 3))
    t = time.perf_counter()
    report = analyze(X, rng.uniform(-1, 1, 40) * 1e300, compute_mds=False)
    assert time.perf_counter() - t < 120
    p = report.persistence
    assert p.erm_converged.all() and (p.erm_interior + p.erm_one_sided >= p.exact).all()


@pytest.mark.parametrize("n_dims", [2, 6])
@pytest.mark.parametrize("step, solver", [("normalized", "active-set"), ("normalized", "iterate"), ("paper", "iterate")])
def test_exact_duplicate_rows_with_duplicate_tol_zero(n_dims, step, solver):
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 1, (12, n_dims))
    X[11] = X[3]
    y = rng.random(12)
    t = time.perf_counter()
    report = analyze(X, y, duplicate_tol=0.0, erm_step=step, erm_solver=solver, compute_mds=False)
    assert time.perf_counter() - t < 120
    assert report.n_points == 12
    assert np.isfinite(report.persistence.erm_interior).all() and report.persistence.erm_converged.all()


def test_points_clustered_within_1e_12_in_6d():
    rng = np.random.default_rng(2)
    X = rng.uniform(0, 1, (60, 6))
    X[:20] = X[0] + rng.uniform(-1, 1, (20, 6)) * 1e-12
    y = rng.random(60)
    for step in ("normalized", "paper"):
        t = time.perf_counter()
        report = analyze(X, y, duplicate_tol=0.0, erm_step=step, compute_mds=False)
        assert time.perf_counter() - t < 120
        p = report.persistence
        assert report.n_points == 60 and p.erm_converged.all()
        assert (p.erm_interior + p.erm_one_sided)[-1] <= (p.erm_interior + p.erm_one_sided)[0]


def _near_collinear_4d() -> tuple[np.ndarray, np.ndarray]:
    """41 points on a segment in 4-D (2 of them repeated), 1e9 from the origin at a spread of 1e3."""
    rng = np.random.default_rng(9733)
    rng.uniform(0, 1, (41, 4))
    X = np.outer(rng.uniform(0, 1, 41), rng.uniform(-1, 1, 4))
    y = np.sin(7 * X).sum(axis=1) + 0.1 * rng.standard_normal(41)
    rows = rng.integers(0, 41, 2)
    X = np.vstack([X, X[rows]])
    y = np.r_[y, y[rows] + 0.01 * rng.standard_normal(2)]
    return (X - 1e6) * 1e3, -1e3 * y


@pytest.mark.parametrize("y_scale", [1.0, 1e147])
def test_paper_rule_on_near_collinear_points_in_4d_finishes(y_scale):
    X, y = _near_collinear_4d()
    t = time.perf_counter()
    report = analyze(X, y * y_scale, erm_step="paper", maximize=True, noise_estimator="close-pairs")
    assert time.perf_counter() - t < 120  # a guard against hangs
    p = report.persistence
    assert report.n_points == 41 and len(report.maxima) == 4
    counts = p.erm_interior + p.erm_one_sided
    assert counts[0] == 4 and counts[-1] == 1 and np.all(np.isfinite(p.eps))
    assert p.erm_converged.dtype == bool and p.erm_converged.size == p.eps.size


def test_iterate_solver_on_tied_values_near_1e300_finishes():
    """28 tied values (and one repeat that differs by 0.4 %) of 1e300 on a 1-D segment far from the origin."""
    rng = np.random.default_rng(411)
    X = rng.uniform(0, 1, (28, 1))
    X = (np.vstack([X, X[[5]]]) - 1e6) * 1e3
    y = np.ones(29) * 1e300
    y[28] = 1.004e300
    t = time.perf_counter()
    report = analyze(X, y, erm_solver="iterate", maximize=False, compute_depth=False)
    assert time.perf_counter() - t < 120  # a guard against hangs
    p = report.persistence
    assert report.n_points == 28 and p.erm_converged.all()
    assert np.array_equal(p.erm_interior + p.erm_one_sided, p.exact)
