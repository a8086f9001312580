"""Halfspace (Tukey) depth of one data point and its barrier vector e^H.

The depth of x = Xn[index] is the fewest *other* data points in a closed
halfspace {z : u . (z - x) >= 0} whose boundary passes through x; the point
itself is not counted. The unit normal u of a minimising halfspace is the
barrier vector e^H: it points out of the data, away from the bulk.

Depth 0 holds exactly when x is not in the (closed) convex hull of the other
points, i.e. when x is a vertex of the data's convex hull: then a hyperplane
separates x strictly from the others (separating hyperplane theorem), and
conversely if x is a convex combination of the others every closed
halfspace through x holds one of them. A point on a hull facet between
vertices has depth >= 1.

Methods: N = 1 counts both sides ("count"); N = 2 sweeps the angle of u over
the arcs between the 2M critical angles (directions orthogonal to some
z - x) in O(M log M) ("angular-sweep"); both are exact. For N >= 3 the exact
value needs O(M^N) candidate normals (O(M^3) work already for N = 3, too slow
for the data sizes of interest), so a search is used ("search", not exact):
see :func:`halfspace_depth`; depth 0 is always decided exactly there (LP).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize
from scipy.special import expit

from tao_opt.topology.maxima import hull_test

__all__ = ["DepthResult", "halfspace_depth", "project_on", "DEFAULT_DIRECTIONS"]

logger = logging.getLogger("tao_opt.topology")

#: Seed used when no generator is given, so that results are reproducible.
DEFAULT_SEED = 20240613
#: Random directions tried by the search for N >= 3.
DEFAULT_DIRECTIONS = 1000
_N_REFINE = 2  # best distinct candidates refined locally
_CHUNK = 512  # directions counted per matrix product (memory M x _CHUNK)


@dataclass(frozen=True)
class DepthResult:
    """Halfspace depth of one point.

    Attributes:
        depth: number of other data points in the closed halfspace
            ``{z : normal . (z - x) >= 0}`` (recounted for ``normal``).
        normal: unit (N,) outward normal of that halfspace, the barrier vector e^H.
        exact: True when ``depth`` is the exact minimum over all halfspaces.
        method: ``"count"`` (N = 1), ``"angular-sweep"`` (N = 2) or ``"search"``.
    """

    depth: int
    normal: np.ndarray
    exact: bool
    method: str


def project_on(Xn: np.ndarray, origin_index: int, normal: np.ndarray) -> np.ndarray:
    """Signed distances ``(Xn - Xn[origin_index]) @ normal`` of all points along ``normal``.

    Units of ``Xn`` (normalised coordinates) when ``normal`` is a unit vector;
    the origin point projects to 0 (the paper's cliff plot abscissa).
    """
    return (np.asarray(Xn, dtype=float) - Xn[origin_index]) @ np.asarray(normal, dtype=float)


def _count(D: np.ndarray, u: np.ndarray) -> int:
    return int(np.count_nonzero(D @ u >= 0.0))


def _depth_1d(D: np.ndarray) -> DepthResult:
    up, down = int(np.count_nonzero(D[:, 0] >= 0)), int(np.count_nonzero(D[:, 0] <= 0))
    normal = np.array([1.0]) if up <= down else np.array([-1.0])
    return DepthResult(min(up, down), normal, True, "count")


def _depth_2d(D: np.ndarray) -> DepthResult:
    """Exact 2-D depth: the count is constant on the open arcs between critical angles.

    A closed halfspace whose boundary line passes through a point holds at
    least as many points as the halfspaces of the neighbouring arcs, so the
    minimum is attained at an arc midpoint.
    """
    two_pi = 2.0 * np.pi
    phi = np.sort(np.mod(np.arctan2(D[:, 1], D[:, 0]), two_pi))
    critical = np.unique(np.mod(np.concatenate([phi + np.pi / 2, phi - np.pi / 2]), two_pi))
    mids = np.append((critical[:-1] + critical[1:]) / 2, (critical[-1] + critical[0] + two_pi) / 2)
    # u at angle t holds the points with angle in [t - pi/2, t + pi/2] (mod 2 pi)
    start = np.mod(mids - np.pi / 2, two_pi)
    doubled = np.concatenate([phi, phi + two_pi])
    counts = np.searchsorted(doubled, start + np.pi, side="right") - np.searchsorted(doubled, start, side="left")
    t = mids[int(np.argmin(counts))]
    normal = np.array([np.cos(t), np.sin(t)])
    return DepthResult(_count(D, normal), normal, True, "angular-sweep")


def _unit_rows(U: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(U, axis=1)
    keep = norms > 0
    return U[keep] / norms[keep, None]


def _candidates(D: np.ndarray, rng: np.random.Generator, n_directions: int, hints: np.ndarray) -> np.ndarray:
    """Random directions (drawn first, so the same rng gives the same set), data-driven ones and hints."""
    n = D.shape[1]
    random = rng.standard_normal((n_directions, n))
    nearest = np.argsort(np.einsum("ij,ij->i", D, D))[: 2 * n + 2]
    cov = np.cov(D, rowvar=False)
    axes = np.linalg.eigh(cov)[1].T
    guided = np.concatenate(
        [
            -D.mean(axis=0, keepdims=True),  # x - mean: away from the bulk
            -D[nearest],  # x - neighbour: away from each near neighbour
            np.eye(n),
            -np.eye(n),
            axes,
            -axes,
            hints,
        ]
    )
    return np.concatenate([_unit_rows(random), _unit_rows(guided)])


def _count_many(D: np.ndarray, U: np.ndarray) -> np.ndarray:
    return np.concatenate([np.count_nonzero(D @ U[s : s + _CHUNK].T >= 0.0, axis=0) for s in range(0, len(U), _CHUNK)])


def _refine(D: np.ndarray, u0: np.ndarray, best: list) -> None:
    """Downhill simplex (Nelder-Mead) on a smoothed count near u0, in tangent coordinates.

    The true count is a step function (Nelder-Mead stalls on its plateaus), so
    the simplex minimises sum(sigmoid(D u / tau)) with tau shrinking from 10 %
    to 1 % of the spread of the projections; every visited direction's true
    count is recorded and the best kept in ``best = [count, u]``.
    """
    n = D.shape[1]
    basis = np.linalg.svd(u0[None, :])[2][1:].T  # (n, n-1) orthonormal complement of u0
    u = u0
    for frac in (0.1, 0.03, 0.01):
        tau = frac * float(np.std(D @ u)) + 1e-300

        def smooth(t: np.ndarray, origin: np.ndarray = u, basis: np.ndarray = basis, tau: float = tau) -> float:
            v = origin + basis @ t
            v = v / np.linalg.norm(v)
            z = D @ v
            c = int(np.count_nonzero(z >= 0.0))
            if c < best[0]:
                best[0], best[1] = c, v
            return float(expit(z / tau).sum())

        res = minimize(
            smooth,
            np.zeros(n - 1),
            method="Nelder-Mead",
            options={"maxfev": 20 * n, "initial_simplex": _simplex(n - 1, 0.2), "xatol": 1e-4, "fatol": 0.5},
        )
        u = u + basis @ res.x
        u = u / np.linalg.norm(u)
        basis = np.linalg.svd(u[None, :])[2][1:].T


def _simplex(dim: int, step: float) -> np.ndarray:
    return np.vstack([np.zeros(dim), step * np.eye(dim)])


def _depth_search(
    D: np.ndarray, rng: np.random.Generator, n_directions: int, hints: np.ndarray, n_refine: int
) -> DepthResult:
    U = _candidates(D, rng, n_directions, hints)
    counts = _count_many(D, U)
    order = np.argsort(counts, kind="stable")
    best = [int(counts[order[0]]), U[order[0]]]
    starts: list[np.ndarray] = []
    for i in order:
        if len(starts) == n_refine or best[0] == 0:
            break
        if all(abs(float(U[i] @ s)) < 0.99 for s in starts):
            starts.append(U[i])
    for s in starts:
        _refine(D, s, best)
    logger.debug("halfspace depth search: %d candidates, best count %d", len(U), best[0])
    if best[0] == 0:
        return DepthResult(0, best[1], True, "search")
    # decide depth 0 exactly: x outside the hull of the others <=> a strictly separating normal (LP)
    hull = hull_test(D)
    if not hull.convex and hull.direction is not None:  # a non-convex test always carries its direction
        return DepthResult(_count(D, hull.direction), hull.direction, True, "search")
    return DepthResult(best[0], best[1], best[0] == 1, "search")


def halfspace_depth(
    Xn: np.ndarray,
    index: int,
    *,
    rng: np.random.Generator | None = None,
    n_directions: int = DEFAULT_DIRECTIONS,
    hints: np.ndarray | None = None,
    n_refine: int = _N_REFINE,
) -> DepthResult:
    """Halfspace (Tukey) depth of ``Xn[index]`` among the other rows of ``Xn``.

    Args:
        Xn: (M, N) data points (normalised coordinates, duplicates merged).
        index: row of the point whose depth is wanted.
        rng: generator for the random directions of the search (N >= 3);
            None uses a fixed seed (:data:`DEFAULT_SEED`), so results repeat.
        n_directions: random directions tried by the search (N >= 3).
        hints: (K, N) more candidate normals for the search (N >= 3), e.g. the
            barrier vector of the same point in the previous generation: with
            a good hint, far fewer random directions are needed.
        n_refine: how many of the best distinct candidates the downhill
            simplex refines (N >= 3; default 2; 0 skips the refinement).

    Returns:
        DepthResult. For N = 1, 2 the depth is exact. For N >= 3 it is the best
        count found by: ``n_directions`` random unit normals (the first draw
        from ``rng``, so the result is never worse than the best of those
        directions), plus x - mean, x minus each of its 2N + 2 nearest
        neighbours, the coordinate axes and principal axes (both signs); then
        a downhill simplex (the paper's method) on a smoothed count from the
        2 best distinct candidates (3 stages of at most 20 N evaluations).
        When that count is not 0, a linear program (the convexity test of
        :func:`~tao_opt.topology.maxima.hull_test`) decides exactly whether
        the point lies outside the hull of the others (depth 0, with its
        separating normal). ``exact`` is True for depth 0 and for depth 1
        (the LP proved depth >= 1 and the search found 1).
        Cost O(M N (n_directions + 120 N)).
    """
    Xn = np.asarray(Xn, dtype=float)
    D = np.delete(Xn - Xn[index], index, axis=0)
    n = Xn.shape[1]
    if n == 1:
        return _depth_1d(D)
    if n == 2:
        return _depth_2d(D)
    if rng is None:
        rng = np.random.default_rng(DEFAULT_SEED)
    hint_rows = np.zeros((0, n)) if hints is None else np.asarray(hints, dtype=float).reshape(-1, n)
    return _depth_search(D, rng, n_directions, hint_rows, n_refine)
