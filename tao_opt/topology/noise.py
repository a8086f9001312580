"""Data diameter and noise level (issue 3, "Noise").

The paper's noise level is ``N_L = mean |J^m - J^n|`` over the pairs of points
closer than 0.5 % of the data diameter ``D``: close points should have close
values, so what differs is noise (plus the slope of the landscape over that
short distance, which makes ``N_L`` an upper estimate of the noise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree

__all__ = [
    "Diameter",
    "CloseDiscrepancy",
    "RepeatNoise",
    "data_diameter",
    "close_pair_discrepancy",
    "repeat_noise",
    "CLOSE_FRACTION",
    "FALLBACK_FRACTION",
    "FALLBACK_MIN_PAIRS",
]

#: Pairs closer than this fraction of the diameter count as "close" (the paper's 0.5 %).
CLOSE_FRACTION = 0.005
#: Fallback when no pair is that close: this fraction of the points' nearest-neighbour pairs, smallest first...
FALLBACK_FRACTION = 0.01
#: ...but at least this many pairs (one pair is no estimate).
FALLBACK_MIN_PAIRS = 3
#: Up to this many points the diameter is computed exactly by blocks of pairwise distances.
EXACT_DIAMETER_MAX_POINTS = 4000
_BLOCK = 512


@dataclass(frozen=True)
class Diameter:
    """Largest pairwise distance of the data.

    Attributes:
        value: the diameter used downstream (exact, or the lower bound).
        lower, upper: bounds on the true diameter (equal when exact).
        exact: whether ``value`` is the true diameter.
        method: ``"single point"``, ``"convex hull"`` (exact, through the hull
            vertices, N <= 3), ``"pairwise blocks"`` (exact, M <= 4000, never
            more than a 512-row block of distances in memory) or
            ``"double sweep"`` (lower bound from farthest-point sweeps; upper
            bound the smaller of the bounding-box diagonal and twice the
            radius about the centroid).
    """

    value: float
    lower: float
    upper: float
    exact: bool
    method: str


def data_diameter(X: np.ndarray, *, rng: np.random.Generator | None = None, sweeps: int = 8) -> Diameter:
    """Diameter of the point set ``X`` (shape ``(M, N)``), Euclidean.

    Exact through the convex hull for ``N <= 3``, exact by blocks for
    ``M <= 4000``, else bounded by ``sweeps`` farthest-point double sweeps
    from random starts (``rng``, seeded 0 when omitted) -- see :class:`Diameter`.
    """
    m, n = X.shape
    if m < 2:
        return Diameter(0.0, 0.0, 0.0, True, "single point")
    if n == 1:
        d = float(X.max() - X.min())
        return Diameter(d, d, d, True, "convex hull")
    if n <= 3:
        try:
            vertices = X[ConvexHull(X).vertices]
        except QhullError:  # flat data: fall through to the other methods
            vertices = None
        if vertices is not None and vertices.shape[0] <= EXACT_DIAMETER_MAX_POINTS:
            d = _blockwise_max_distance(vertices)
            return Diameter(d, d, d, True, "convex hull")
    if m <= EXACT_DIAMETER_MAX_POINTS:
        d = _blockwise_max_distance(X)
        return Diameter(d, d, d, True, "pairwise blocks")
    return _double_sweep(X, rng if rng is not None else np.random.default_rng(0), sweeps)


def _blockwise_max_distance(X: np.ndarray) -> float:
    sq = np.einsum("ij,ij->i", X, X)
    best = 0.0
    for start in range(0, X.shape[0], _BLOCK):
        block = X[start : start + _BLOCK]
        d2 = sq[start : start + _BLOCK, None] + sq[None, :] - 2.0 * block @ X.T
        best = max(best, float(d2.max()))
    return math.sqrt(max(best, 0.0))


def _double_sweep(X: np.ndarray, rng: np.random.Generator, sweeps: int) -> Diameter:
    lower = 0.0
    for start in rng.choice(X.shape[0], size=min(sweeps, X.shape[0]), replace=False):
        a, reach = int(start), 0.0
        for _ in range(6):  # a -> farthest b -> farthest from b ...: stops growing in a few steps
            dist = np.linalg.norm(X - X[a], axis=1)
            b = int(dist.argmax())
            if dist[b] <= reach:
                break
            reach, a = float(dist[b]), b
        lower = max(lower, reach)
    box = float(np.linalg.norm(X.max(axis=0) - X.min(axis=0)))
    radius = float(np.linalg.norm(X - X.mean(axis=0), axis=1).max())
    upper = max(min(box, 2.0 * radius), lower)
    return Diameter(lower, lower, upper, lower == upper, "double sweep")


@dataclass(frozen=True)
class CloseDiscrepancy:
    """Value differences of close pairs.

    Attributes:
        level: mean ``|J^m - J^n|`` over the pairs (the paper's ``N_L``).
        max_discrepancy: the largest such difference.
        n_pairs: number of pairs used.
        threshold: the distance below which pairs were taken (0.5 % of D),
            or, for the fallback, the largest distance among the pairs used.
        method: ``"close pairs"`` or ``"nearest pairs"`` (fallback).
    """

    level: float
    max_discrepancy: float
    n_pairs: int
    threshold: float
    method: str


def close_pair_discrepancy(
    X: np.ndarray, values: np.ndarray, diameter: float, *, tree: cKDTree | None = None,
    nearest: tuple[np.ndarray, np.ndarray] | None = None,
) -> CloseDiscrepancy:
    """The paper's noise level from the pairs closer than ``CLOSE_FRACTION * diameter``.

    Fallback when no pair is that close: each point's nearest-neighbour pair
    (deduplicated), the ``max(FALLBACK_MIN_PAIRS, ceil(FALLBACK_FRACTION * M))``
    shortest of them -- the closest pairs the data has, which keeps the
    estimate local while averaging over more than one pair. ``nearest``: each
    point's nearest other point as ``(distance, index)`` arrays of shape
    ``(M,)``, to skip that query.
    """
    tree = cKDTree(X) if tree is None else tree
    threshold = CLOSE_FRACTION * diameter
    pairs = tree.query_pairs(r=threshold, output_type="ndarray") if threshold > 0 else np.zeros((0, 2), int)
    method = "close pairs"
    if len(pairs) == 0:
        pairs, threshold = _nearest_pairs(X, tree, nearest)
        method = "nearest pairs"
    diffs = np.abs(values[pairs[:, 0]] - values[pairs[:, 1]])
    return CloseDiscrepancy(float(diffs.mean()), float(diffs.max()), int(len(pairs)), float(threshold), method)


def _nearest_pairs(X: np.ndarray, tree: cKDTree,
                   nearest: tuple[np.ndarray, np.ndarray] | None) -> tuple[np.ndarray, float]:
    own = np.arange(X.shape[0])
    if nearest is None:
        dist, idx = tree.query(X, k=2)
        other = np.where(idx[:, 0] == own, idx[:, 1], idx[:, 0])
        d = dist[:, 1]
    else:
        d, other = np.asarray(nearest[0], dtype=float), np.asarray(nearest[1])
    pairs = np.sort(np.column_stack([own, other]), axis=1)
    pairs, first = np.unique(pairs, axis=0, return_index=True)
    d = d[first]
    n_keep = min(len(pairs), max(FALLBACK_MIN_PAIRS, math.ceil(FALLBACK_FRACTION * X.shape[0])))
    keep = np.argsort(d, kind="stable")[:n_keep]
    return pairs[keep], float(d[keep].max())


@dataclass(frozen=True)
class RepeatNoise:
    """Noise estimated from repeated evaluations of the same point.

    Attributes:
        std: pooled sample standard deviation,
            ``sqrt(sum (n_i - 1) s_i^2 / sum (n_i - 1))`` over the points
            evaluated ``n_i >= 2`` times; ``None`` without repeats.
        mean_abs_difference: ``2 std / sqrt(pi)``, the expected ``|e1 - e2|``
            of two independent Gaussian errors of that deviation, which is
            what ``N_L`` measures: comparable with it.
        n_repeated: number of points evaluated more than once.
        n_evaluations: evaluations of those points.
    """

    std: float | None
    mean_abs_difference: float | None
    n_repeated: int
    n_evaluations: int


def repeat_noise(counts: np.ndarray, spread: np.ndarray) -> RepeatNoise:
    """Pool the per-point spreads of :class:`~tao_opt.topology.duplicates.MergedPoints`."""
    rep = counts > 1
    if not rep.any():
        return RepeatNoise(None, None, 0, 0)
    dof = counts[rep] - 1
    std = float(np.sqrt((dof * spread[rep] ** 2).sum() / dof.sum()))
    return RepeatNoise(std, 2.0 * std / math.sqrt(math.pi), int(rep.sum()), int(counts[rep].sum()))
