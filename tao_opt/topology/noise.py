"""Data diameter and the whole-data noise level N_L (the paper's close pairs, and the slope-corrected variant).

The paper's noise level is ``N_L = mean |J^m - J^n|`` over the pairs of points
closer than 0.5 % of the data diameter ``D``: close points should have close
values, so what differs is noise (plus the slope of the landscape over that
short distance, which makes ``N_L`` an upper estimate of the noise).

On sparse data that slope term can dominate: the close pairs are close on the
scale of the box, not on the scale of the landscape's ripples, and ``N_L``
comes out many times the noise (figures in ``docs/design/0004``).
:func:`corrected_close_pair_level` removes it: each
pair's difference is corrected by a local linear fit's slope over the pair,
and when what remains still grows with the pair distance (the landscape varies
below the data spacing) the value at distance 0 of a robust line through the
pairs is taken; with fewer than :data:`MIN_TREND_PAIRS` pairs there is no
estimate at all.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree

from tao_opt.topology.significance import kendall_greater, theil_sen_slope
from tao_opt.validation import check_int

__all__ = [
    "Diameter",
    "CloseDiscrepancy",
    "RepeatNoise",
    "CorrectedDiscrepancy",
    "data_diameter",
    "close_pair_discrepancy",
    "corrected_close_pair_level",
    "repeat_noise",
    "CLOSE_FRACTION",
    "FALLBACK_FRACTION",
    "FALLBACK_MIN_PAIRS",
    "MIN_TREND_PAIRS",
    "TREND_ALPHA",
    "TREND_MAX_PAIRS",
]

logger = logging.getLogger("tao_opt.topology.noise")

#: Pairs closer than this fraction of the diameter count as "close" (the paper's 0.5 %).
CLOSE_FRACTION = 0.005
#: Fallback when no pair is that close: this fraction of the points' nearest-neighbour pairs, smallest first...
FALLBACK_FRACTION = 0.01
#: ...but at least this many pairs (one pair is no estimate).
FALLBACK_MIN_PAIRS = 3
#: Up to this many points the diameter is computed exactly by blocks of pairwise distances.
EXACT_DIAMETER_MAX_POINTS = 4000
_BLOCK = 512
#: Fewest close pairs for :func:`corrected_close_pair_level` to give a level: below it the
#: trend test has no power (a landscape slope cannot be told from noise) and the mean of a few
#: half-normal differences is uncertain by more than 24 % (relative standard error 0.76 / sqrt(n)).
MIN_TREND_PAIRS = 10
#: One-sided significance level of the trend test (|J^m - J^n| rising with the pair distance).
TREND_ALPHA = 0.05
#: The slope correction, trend test and line use at most this many pairs, evenly spread over the
#: pairs in order of distance (the Theil-Sen line costs the square of the count). Not the closest:
#: in a GA archive those are mostly parent-child pairs, whose parent was selected for a lucky
#: draw, and their mean |difference| runs above the noise.
TREND_MAX_PAIRS = 400
#: Mean over median of a half-normal distribution, ``sqrt(2 / pi) / (sqrt(2) erfinv(1/2))``:
#: turns a median ``|e1 - e2|`` into the mean that ``N_L`` is.
HALF_NORMAL_MEAN_OVER_MEDIAN = 1.1829454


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
        pairs: the index pairs used, shape ``(n_pairs, 2)`` (for
            :func:`corrected_close_pair_level`, which need not query them again).
    """

    level: float
    max_discrepancy: float
    n_pairs: int
    threshold: float
    method: str
    pairs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=int), repr=False, compare=False)


def close_pair_discrepancy(
    X: np.ndarray,
    values: np.ndarray,
    diameter: float,
    *,
    tree: cKDTree | None = None,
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
    pairs = _close_pairs(tree, threshold)
    method = "close pairs"
    if len(pairs) == 0:
        pairs, threshold = _nearest_pairs(X, tree, nearest)
        method = "nearest pairs"
    diffs = np.abs(values[pairs[:, 0]] - values[pairs[:, 1]])
    return CloseDiscrepancy(float(diffs.mean()), float(diffs.max()), int(len(pairs)), float(threshold), method, pairs)


def _close_pairs(tree: cKDTree, threshold: float) -> np.ndarray:
    """Index pairs ``(i, j)``, ``i < j``, closer than ``threshold`` (shape ``(P, 2)``)."""
    if threshold <= 0:
        return np.zeros((0, 2), dtype=int)
    return tree.query_pairs(r=threshold, output_type="ndarray")


@dataclass(frozen=True)
class CorrectedDiscrepancy:
    """Noise level of the close pairs with the landscape's contribution removed.

    Attributes:
        level: the estimate, objective units (a mean ``|e1 - e2|``, comparable
            with the paper's ``N_L``); ``None`` with fewer than ``min_pairs``
            close pairs (no estimate).
        close_pair_level: the paper's ``N_L``, mean ``|J^m - J^n|`` over the
            close pairs (NaN without any).
        n_pairs: number of close pairs (closer than ``CLOSE_FRACTION * D``).
        trend_p_value: one-sided p-value of Kendall's test that the
            slope-corrected differences rise with the pair distance (None when
            not tested).
        trend_slope: Theil-Sen slope of the slope-corrected ``|difference|``
            against the pair distance, objective units per unit of distance
            (None unless the trend was significant).
        trend: whether that trend was significant (``level`` is then the
            Theil-Sen line's value at distance 0).
        threshold: the close-pair distance (``CLOSE_FRACTION * D``).
    """

    level: float | None
    close_pair_level: float
    n_pairs: int
    trend_p_value: float | None
    trend_slope: float | None
    trend: bool
    threshold: float


def corrected_close_pair_level(
    X: np.ndarray,
    values: np.ndarray,
    diameter: float,
    *,
    tree: cKDTree | None = None,
    min_pairs: int = MIN_TREND_PAIRS,
    alpha: float = TREND_ALPHA,
    pairs: np.ndarray | None = None,
) -> CorrectedDiscrepancy:
    """The close-pair noise level without the landscape's change over the pairs.

    For a close pair ``(m, n)`` (closer than ``CLOSE_FRACTION * diameter``, the paper's
    ``0.005 D``), ``J^m - J^n`` is two noise draws plus the landscape's change over the pair,
    ``g . (x^m - x^n)`` to second order for the gradient ``g`` at the midpoint. Each pair's
    difference is corrected by ``g`` from a least-squares linear fit over the ``2 (N + 1)``
    points nearest the midpoint (only along directions in which they spread more than the
    pair's distance); ``level`` is the mean ``|r|`` of the residuals. When ``|r|`` still rises
    with the distance (one-sided Kendall test at ``alpha``) ``level`` is instead the value at
    distance 0 of a Theil-Sen line, clipped to ``[0, mean |r|]``. Fewer than ``min_pairs``
    close pairs (at most :data:`TREND_MAX_PAIRS` are used): ``level=None``. The steps and
    their measured behaviour: "Landscape-corrected noise level" in ``docs/method-notes.md``.

    Args:
        X: points, shape ``(M, N)`` (normalised coordinates, as the analysis uses).
        values: their values, shape ``(M,)``, objective units.
        diameter: data diameter ``D`` (units of ``X``).
        tree: a k-d tree of ``X`` to reuse.
        min_pairs: fewest close pairs for an estimate (integer >= 3).
        alpha: significance level of the trend test, in (0, 1).
        pairs: the close pairs of ``X`` when already known (the ``pairs`` of
            :func:`close_pair_discrepancy` with method ``"close pairs"``), to
            skip the query.

    Returns:
        :class:`CorrectedDiscrepancy`; ``level`` in objective units (None: too few pairs).

    Raises:
        ValueError: ``min_pairs`` or ``alpha`` out of range, or ``X`` and
            ``values`` of mismatched shapes.
    """
    check_int("min_pairs", min_pairs, minimum=3)
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float)) or not 0 < alpha < 1:
        raise ValueError(f"alpha must be a number in (0, 1), got {alpha!r}")
    X = np.asarray(X, dtype=float)
    values = np.asarray(values, dtype=float)
    if X.ndim != 2 or values.shape != (X.shape[0],):
        raise ValueError(f"X must be (M, N) and values (M,), got shapes {X.shape} and {values.shape}")
    tree = cKDTree(X) if tree is None else tree
    threshold = float(CLOSE_FRACTION * diameter)
    pairs = _close_pairs(tree, threshold) if pairs is None else np.asarray(pairs)
    n_pairs = int(len(pairs))
    if n_pairs == 0:
        return CorrectedDiscrepancy(None, math.nan, 0, None, None, False, threshold)
    delta = X[pairs[:, 0]] - X[pairs[:, 1]]
    d = np.sqrt((delta**2).sum(axis=1))
    diff = values[pairs[:, 0]] - values[pairs[:, 1]]
    mean = float(np.abs(diff).mean())
    if n_pairs < min_pairs:
        return CorrectedDiscrepancy(None, mean, n_pairs, None, None, False, threshold)
    if n_pairs > TREND_MAX_PAIRS:  # every (P / TREND_MAX_PAIRS)-th pair in order of distance
        keep = np.argsort(d, kind="stable")[np.linspace(0, n_pairs - 1, TREND_MAX_PAIRS).round().astype(int)]
        pairs, delta, d, diff = pairs[keep], delta[keep], d[keep], diff[keep]
    r = diff - _midpoint_slopes(X, values, tree, pairs, d, delta)
    a = np.abs(r)
    level = float(a.mean())
    if np.ptp(d) == 0 or np.ptp(a) == 0:
        return CorrectedDiscrepancy(level, mean, n_pairs, None, None, False, threshold)
    p_value = kendall_greater(d, a)
    if not math.isfinite(p_value):
        return CorrectedDiscrepancy(level, mean, n_pairs, None, None, False, threshold)
    if p_value >= alpha:
        return CorrectedDiscrepancy(level, mean, n_pairs, p_value, None, False, threshold)
    slope = theil_sen_slope(a, d)
    at_zero = HALF_NORMAL_MEAN_OVER_MEDIAN * float(np.median(a - max(slope, 0.0) * d))
    logger.debug(
        "close pairs: slope-corrected |dJ| rises with distance (Kendall p = %.3g, Theil-Sen slope %.3g); "
        "N_L %.4g -> %.4g at distance 0",
        p_value,
        slope,
        level,
        min(max(at_zero, 0.0), level),
    )
    return CorrectedDiscrepancy(min(max(at_zero, 0.0), level), mean, n_pairs, p_value, slope, True, threshold)


def _midpoint_slopes(
    X: np.ndarray, values: np.ndarray, tree: cKDTree, pairs: np.ndarray, d: np.ndarray, delta: np.ndarray
) -> np.ndarray:
    """``g . delta`` per pair, ``g`` the fitted gradient at its midpoint (see :func:`corrected_close_pair_level`)."""
    m, n = X.shape
    k = min(2 * (n + 1), m - 2)
    out = np.zeros(len(pairs))
    if k < 2:
        return out
    mid = 0.5 * (X[pairs[:, 0]] + X[pairs[:, 1]])
    _, idx = tree.query(mid, k=min(m, k + 2))
    for i, (p, q) in enumerate(pairs):
        nb = idx[i][(idx[i] != p) & (idx[i] != q)][:k]
        C = X[nb] - X[nb].mean(axis=0)
        U, S, Vt = np.linalg.svd(C, full_matrices=False)
        use = S / math.sqrt(len(nb)) > d[i]  # directions along which the neighbours spread more than the pair
        if not use.any():
            continue
        v = values[nb] - values[nb].mean()
        g = Vt[use].T @ ((U[:, use].T @ v) / S[use])
        out[i] = float(g @ delta[i])
    return out


def _nearest_pairs(
    X: np.ndarray, tree: cKDTree, nearest: tuple[np.ndarray, np.ndarray] | None
) -> tuple[np.ndarray, float]:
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
