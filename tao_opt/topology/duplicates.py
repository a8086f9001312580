"""Merging repeated evaluations of one point (the paper's data cleaning)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

__all__ = ["MergedPoints", "merge_duplicates", "close_pairs", "near_rows", "DEFAULT_DUPLICATE_TOL"]

#: Two points closer than this (Euclidean, normalised coordinates) are one point.
DEFAULT_DUPLICATE_TOL = 1e-9


@dataclass(frozen=True)
class MergedPoints:
    """Result of :func:`merge_duplicates`.

    Attributes:
        X: one row per distinct point: the mean of the merged rows' coordinates.
        y: mean value of each distinct point's evaluations.
        counts: number of evaluations merged into each distinct point.
        spread: sample standard deviation (ddof=1) of those evaluations; 0 for a
            single evaluation.
        groups: for each input row, the index of the distinct point it joined.
    """

    X: np.ndarray
    y: np.ndarray
    counts: np.ndarray
    spread: np.ndarray
    groups: np.ndarray

    @property
    def has_repeats(self) -> bool:
        """True when at least one point was evaluated more than once."""
        return bool((self.counts > 1).any())


def close_pairs(X: np.ndarray, tol: float) -> np.ndarray:
    """Index pairs ``(i, j)``, ``i < j``, with ``||X[i] - X[j]|| <= tol``.

    A sweep along a fixed generic direction w (unit length): two rows within
    ``tol`` have projections within ``tol`` (Cauchy-Schwarz), so only rows whose
    projections are that close are compared in full. A generic direction, not a
    coordinate axis, because GA offspring often share exact coordinate values.
    With the tiny tolerances used for duplicates this is O(M log M), where a
    k-d tree in many dimensions is far slower.
    """
    if tol <= 0 or len(X) < 2:
        return np.zeros((0, 2), dtype=int)
    key_all = X @ _sweep_direction(X.shape[1])
    order = np.argsort(key_all, kind="stable")
    key = key_all[order]
    reach = np.searchsorted(key, key + tol, side="right") - np.arange(len(key)) - 1
    if not reach.any():
        return np.zeros((0, 2), dtype=int)
    if reach.sum() > 50 * len(X):  # a coarse tolerance: a tree is the better tool
        return cKDTree(X).query_pairs(r=tol, output_type="ndarray")
    starts = np.flatnonzero(reach)
    first = np.repeat(starts, reach[starts])
    offsets = np.arange(first.size) - np.repeat(np.cumsum(reach[starts]) - reach[starts], reach[starts])
    second = first + 1 + offsets
    a, b = order[first], order[second]
    close = np.linalg.norm(X[a] - X[b], axis=1) <= tol
    return np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)[close]


def near_rows(Q: np.ndarray, X: np.ndarray, tol: float) -> np.ndarray:
    """For each row of ``Q``: does some row of ``X`` lie within ``tol`` of it (Euclidean)?

    The sweep of :func:`close_pairs` with ``X`` sorted once and each query row
    located by bisection: O((M + n) log M) for M rows of ``X`` and n queries,
    without re-sorting ``X`` together with the queries. Returns a boolean array
    of length ``len(Q)``.
    """
    found = np.zeros(len(Q), dtype=bool)
    if tol < 0 or len(Q) == 0 or len(X) == 0:
        return found
    w = _sweep_direction(X.shape[1])
    key_all = X @ w
    order = np.argsort(key_all, kind="stable")
    key, q = key_all[order], Q @ w
    lo = np.searchsorted(key, q - tol, side="left")
    span = np.searchsorted(key, q + tol, side="right") - lo
    if span.sum() > 50 * len(Q):  # a coarse tolerance: a tree is the better tool
        distance, _ = cKDTree(X).query(Q, k=1, distance_upper_bound=tol * (1 + 1e-12) + 1e-300)
        return np.isfinite(distance) & (distance <= tol)
    rows = np.repeat(np.arange(len(Q)), span)
    offsets = np.arange(rows.size) - np.repeat(np.cumsum(span) - span, span)
    partners = order[lo[rows] + offsets]
    close = np.linalg.norm(Q[rows] - X[partners], axis=1) <= tol
    found[rows[close]] = True
    return found


def _sweep_direction(dim: int) -> np.ndarray:
    # fractional parts of multiples of the golden ratio: fixed, and generic for any data
    w = (np.arange(1, dim + 1) * 0.6180339887498949) % 1.0 + 0.5
    return w / np.linalg.norm(w)


def merge_duplicates(X: np.ndarray, y: np.ndarray, tol: float = DEFAULT_DUPLICATE_TOL) -> MergedPoints:
    """Merge rows of ``X`` closer than ``tol`` (chains of close rows merge too).

    ``X`` must already be in the coordinates in which ``tol`` is meant
    (tao-opt passes normalised coordinates). Distinct points keep the order of
    their first occurrence. Inputs are assumed valid (finite, matching shapes).
    """
    X = np.asarray(X, dtype=float)
    y = np.asarray(y, dtype=float)
    m = X.shape[0]
    if m == 0:
        empty = np.zeros(0)
        return MergedPoints(X.copy(), y.copy(), np.zeros(0, dtype=int), empty, np.zeros(0, dtype=int))
    pairs = close_pairs(X, tol)
    if len(pairs) == 0:
        return MergedPoints(X.copy(), y.copy(), np.ones(m, dtype=int), np.zeros(m), np.arange(m))
    else:
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(m, m))
        _, labels = connected_components(graph, directed=False)
        # relabel by first occurrence so that the output keeps the input order
        _, first = np.unique(labels, return_index=True)
        order = np.argsort(first)
        rank = np.empty_like(order)
        rank[order] = np.arange(order.size)
        groups = rank[labels]
    n = int(groups.max()) + 1
    counts = np.bincount(groups, minlength=n)
    y_sum = np.bincount(groups, weights=y, minlength=n)
    y_mean = y_sum / counts
    sq = np.bincount(groups, weights=(y - y_mean[groups]) ** 2, minlength=n)
    spread = np.where(counts > 1, np.sqrt(sq / np.maximum(counts - 1, 1)), 0.0)
    Xm = np.zeros((n, X.shape[1]))
    np.add.at(Xm, groups, X)
    Xm /= counts[:, None]
    return MergedPoints(Xm, y_mean, counts, spread, groups)
