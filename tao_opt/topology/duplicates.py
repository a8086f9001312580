"""Merging repeated evaluations of one point (the paper's data cleaning)."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

__all__ = ["MergedPoints", "merge_duplicates", "close_pairs", "near_rows", "NearIndex", "DEFAULT_DUPLICATE_TOL"]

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

    Returns a boolean array of length ``len(Q)``. To ask many times of a
    growing ``X``, keep a :class:`NearIndex` instead.
    """
    if len(X) == 0 or tol < 0:
        return np.zeros(len(Q), dtype=bool)
    return NearIndex(X.shape[1], tol, X).near(Q)


class NearIndex:
    """Rows bucketed by their position along the sweep direction of :func:`close_pairs`.

    Two rows within ``tol`` have sweep keys within ``tol`` (Cauchy-Schwarz), so
    a query only compares, in full, the rows of the one or two buckets (of
    width ``2 tol``) its key interval touches. Appending is O(1) per row and a
    query O(1) per row plus the rows compared, so an archive that grows by a
    generation at a time is indexed once, not re-sorted per query. With a
    coarse tolerance in dense data the buckets fill up: that is where
    :func:`close_pairs` switches to a k-d tree, and where this index is slow.

    Args:
        dim: number of coordinates.
        tol: the distance (>= 0) within which rows are "near".
        X: initial rows, shape ``(M, dim)``.
    """

    def __init__(self, dim: int, tol: float, X: np.ndarray | None = None) -> None:
        self._w = _sweep_direction(dim)
        self._tol = float(tol)
        self._width = max(2.0 * self._tol, 1e-12)
        self._X = np.zeros((64, dim))
        self._n = 0
        self._buckets: dict[int, list[int]] = {}
        if X is not None and len(X):
            self.extend(X)

    def __len__(self) -> int:
        return self._n

    def extend(self, rows: np.ndarray) -> None:
        """Add ``rows`` (shape ``(n, dim)``); they get the next row numbers."""
        rows = np.asarray(rows, dtype=float)
        n, k = self._n, rows.shape[0]
        if n + k > self._X.shape[0]:
            grown = np.zeros((max(2 * self._X.shape[0], n + k), self._X.shape[1]))
            grown[:n] = self._X[:n]
            self._X = grown
        self._X[n : n + k] = rows
        buckets = self._buckets
        for i, bucket in enumerate(np.floor(rows @ self._w / self._width).astype(np.int64).tolist(), start=n):
            if bucket in buckets:
                buckets[bucket].append(i)
            else:
                buckets[bucket] = [i]
        self._n = n + k

    def near(self, Q: np.ndarray, *, within: bool = False) -> np.ndarray:
        """For each row of ``Q``: is some held row within ``tol``?

        With ``within=True`` a row also counts when an earlier row of ``Q`` is
        within ``tol`` of it (the later of each pair :func:`close_pairs` finds
        in ``Q``; like :func:`close_pairs`, a tolerance of 0 finds no pair).
        """
        found = np.zeros(len(Q), dtype=bool)
        if within:
            found[close_pairs(Q, self._tol)[:, 1]] = True
        if len(Q) == 0 or self._n == 0:
            return found
        key = Q @ self._w
        reach = self._tol + 1e-12 * (1.0 + np.abs(key))  # rounding of the keys: exact copies are always compared
        first = np.floor((key - reach) / self._width).astype(np.int64).tolist()
        last = np.floor((key + reach) / self._width).astype(np.int64).tolist()
        buckets = self._buckets
        hits = [
            i for i, lo, hi in zip(range(len(first)), first, last)
            if lo in buckets or hi in buckets or (hi - lo > 1 and any(b in buckets for b in range(lo + 1, hi)))
        ]  # fmt: skip
        if not hits:
            return found
        queries: list[int] = []
        partners: list[int] = []
        for i in hits:
            for bucket in range(first[i], last[i] + 1):
                held = buckets.get(bucket, ())
                queries += [i] * len(held)
                partners += held
        q = np.array(queries)
        close = np.linalg.norm(Q[q] - self._X[np.array(partners)], axis=1) <= self._tol
        found[q[close]] = True
        return found


@functools.lru_cache(maxsize=64)
def _sweep_direction(dim: int) -> np.ndarray:
    # fractional parts of multiples of the golden ratio: fixed, and generic for any data
    # (cached: the GA asks for it several times per generation, and computing it costs more than using it)
    w = (np.arange(1, dim + 1) * 0.6180339887498949) % 1.0 + 0.5
    w = w / np.linalg.norm(w)
    w.setflags(write=False)
    return w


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
    # sums and squares of huge (or tiny) values overflow (underflow): work on an exact power-of-two rescaling
    ys = _shift(y, _SQUARE_SAFE)
    y_scaled = np.ldexp(y, -ys)
    y_mean_scaled = _within_groups(np.bincount(groups, weights=y_scaled, minlength=n) / counts, y_scaled, groups, n)
    sq = np.bincount(groups, weights=(y_scaled - y_mean_scaled[groups]) ** 2, minlength=n)
    spread = np.where(counts > 1, np.sqrt(sq / np.maximum(counts - 1, 1)), 0.0)
    with np.errstate(over="ignore"):  # a spread beyond float64 (values of both signs near the limit) stays inf
        y_mean, spread = np.ldexp(y_mean_scaled, ys), np.ldexp(spread, ys)
    xs = _shift(X, _SUM_SAFE)
    Xm = np.zeros((n, X.shape[1]))
    np.add.at(Xm, groups, np.ldexp(X, -xs))
    Xm = np.ldexp(Xm / counts[:, None], xs)
    return MergedPoints(Xm, y_mean, counts, spread, groups)


def _within_groups(means: np.ndarray, v: np.ndarray, groups: np.ndarray, n: int) -> np.ndarray:
    """The group means clipped to each group's range: a rounded sum over the count can fall an ulp
    outside it (three copies of 1e200 average to 9.999999999999998e199), and a merged value must
    never lie outside the values it merges."""
    lo = np.full(n, np.inf)
    hi = np.full(n, -np.inf)
    np.minimum.at(lo, groups, v)
    np.maximum.at(hi, groups, v)
    return np.minimum(np.maximum(means, lo), hi)


_SQUARE_SAFE = 400  # |v| in [2**-400, 2**400]: squares and sums of squares stay normal floats
_SUM_SAFE = 900  # |v| below 2**900: sums of up to 2**100 of them stay finite


def _shift(a: np.ndarray, safe: int) -> int:
    """0 when ``max |a|`` is within ``[2**-safe, 2**safe]`` (or 0), else its binary exponent."""
    top = float(np.max(np.abs(a))) if a.size else 0.0
    if top == 0.0:
        return 0
    exponent = math.frexp(top)[1]
    return exponent if abs(exponent) > safe else 0
