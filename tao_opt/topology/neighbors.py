"""k-d tree neighbourhoods, grown only for the points that need it.

The paper's maxima test looks at the nearest neighbours of a point "nearest
first" until the first one that is not lower. Most points stop after a few
neighbours; only candidate maxima (the first ``N + 1`` neighbours all lower)
need longer lists, and the global maximum needs all ``M - 1``. This module
queries a :class:`scipy.spatial.cKDTree` for a short list for every point and
grows (doubles) the list only for those points, so no ``M x M`` matrix is ever
formed.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["Neighborhoods", "NeighborCache", "query_neighbors", "leading_lower_count"]


def query_neighbors(tree: cKDTree, X: np.ndarray, rows: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` nearest neighbours of ``X[rows]`` other than the point itself.

    Returns ``(dist, idx)``, both of shape ``(len(rows), k)``, nearest first;
    ``k`` is capped at ``M - 1``. Distances are Euclidean in the coordinates of
    ``X``.
    """
    m_total = X.shape[0]
    k = min(k, m_total - 1)
    dist, idx = tree.query(X[rows], k=k + 1, workers=-1)
    dist = np.atleast_2d(dist).reshape(len(rows), k + 1)
    idx = np.atleast_2d(idx).reshape(len(rows), k + 1)
    if k >= 0 and np.any(idx >= m_total):  # the tree's "no neighbour" marker: distances overflowed or are NaN
        raise ValueError(
            "point coordinates are too large (or not finite): their distances overflow float64; "
            "scale the coordinates down"
        )
    not_self = idx != rows[:, None]
    # self is normally column 0; a stable sort keeps the order of the others
    order = np.argsort(~not_self, axis=1, kind="stable")[:, :k]
    return np.take_along_axis(dist, order, 1), np.take_along_axis(idx, order, 1)


def leading_lower_count(values: np.ndarray, rows: np.ndarray, neighbor_idx: np.ndarray, tie: float) -> np.ndarray:
    """Number of leading neighbours that are lower, for each of ``rows``.

    A neighbour ``k`` of point ``m`` is *lower* when ``values[k] < values[m] - tie``;
    a tie (within ``tie``) is not lower, so a flat plateau has no maxima.
    Returns, per row, the count of neighbours before the first that is not
    lower (the paper's largest maximal neighbourhood size, capped at the list
    length ``neighbor_idx.shape[1]``).
    """
    lower = values[neighbor_idx] < (values[rows] - tie)[:, None]
    width = neighbor_idx.shape[1]
    first_not_lower = np.argmin(lower, axis=1)
    return np.where(lower.all(axis=1), width, first_not_lower)


class Neighborhoods:
    """Nearest-neighbour lists of a fixed point set, grown on demand.

    This is a mutable cache, not a result: build it once per data set and pass
    it to :func:`tao_opt.topology.maxima.classify_maxima` (and the ERM) so that
    neighbour lists are shared across calls and persistence levels.

    Args:
        X: points, shape ``(M, N)``, the coordinates in which distances are
            meant (tao-opt passes normalised ones).
        base_k: length of the list queried for every point; the paper's tests
            need ``N + 1`` (the default).
        tree: an existing ``cKDTree`` of ``X`` to reuse.
    """

    def __init__(self, X: np.ndarray, *, base_k: int | None = None, tree: cKDTree | None = None) -> None:
        self.X = np.asarray(X, dtype=float)
        self.n_points, self.n_dims = self.X.shape
        self.tree = cKDTree(self.X) if tree is None else tree
        k = self.n_dims + 1 if base_k is None else base_k
        self.base_k = min(k, self.n_points - 1)
        rows = np.arange(self.n_points)
        self.base_dist, self.base_idx = query_neighbors(self.tree, self.X, rows, self.base_k)
        self._long: dict[int, np.ndarray] = {}
        self.was_extended = False  # built from an earlier point set by :meth:`extended`

    def extended(self, X: np.ndarray, *, base_k: int | None = None) -> Neighborhoods:
        """Neighbourhoods of ``X`` when ``X`` starts with this object's points, in the same order.

        Only the new rows are queried; the base lists of the old rows are merged
        with their distances to the new rows (an old point's new neighbours can
        only be new points). Otherwise (other leading rows, another ``base_k``,
        more new rows than old ones) the lists are built afresh. Either way the
        result equals ``Neighborhoods(X, base_k=base_k)`` up to the order of
        neighbours at exactly equal distances. Grown lists are not carried over.
        """
        X = np.asarray(X, dtype=float)
        k = X.shape[1] + 1 if base_k is None else base_k
        m_old, m = self.n_points, X.shape[0]
        reusable = (
            X.ndim == 2
            and X.shape[1] == self.n_dims
            and m_old < m <= 2 * m_old
            and k == self.base_k
            and k <= m_old - 1
            and np.array_equal(X[:m_old], self.X)
        )
        if not reusable:
            return Neighborhoods(X, base_k=base_k)
        grown = object.__new__(Neighborhoods)
        grown.X, (grown.n_points, grown.n_dims), grown.base_k = X, X.shape, k
        grown.tree = cKDTree(X)
        grown._long = {}
        grown.was_extended = True
        new_rows = np.arange(m_old, m)
        new_dist, new_idx = query_neighbors(grown.tree, X, new_rows, k)
        old_dist, old_idx = _merge_new_points(self.base_dist, self.base_idx, X, m_old, k)
        grown.base_dist = np.concatenate([old_dist, new_dist])
        grown.base_idx = np.concatenate([old_idx, new_idx])
        return grown

    def neighbors(self, row: int) -> np.ndarray:
        """The longest neighbour list known for ``row`` (indices, nearest first)."""
        return self._long.get(row, self.base_idx[row])

    def run_lengths(self, values: np.ndarray, tie: float) -> np.ndarray:
        """Largest maximal neighbourhood size ``L`` of every point for ``values``.

        ``L[m]`` is the number of nearest neighbours of point ``m`` before the
        first that is not lower (see :func:`leading_lower_count`). It is exact
        for every point with ``L >= base_k`` (those lists are grown until a
        not-lower neighbour appears or all ``M - 1`` are used) and, for the
        others, exact too since the first not-lower neighbour is in the base
        list.
        """
        L = leading_lower_count(values, np.arange(self.n_points), self.base_idx, tie)
        full = np.flatnonzero(L >= self.base_k)
        if full.size and self.base_k < self.n_points - 1:
            L[full] = self._grow(full, values, tie)
        return L

    def _grow(self, rows: np.ndarray, values: np.ndarray, tie: float) -> np.ndarray:
        """Exact ``L`` for ``rows`` whose base list is all lower, doubling their lists."""
        out = np.empty(rows.size, dtype=int)
        pending = rows
        last = self.n_points - 1
        while pending.size:
            still = []
            counts = {}
            for r in pending:
                nb = self.neighbors(int(r))
                c = int(leading_lower_count(values, np.array([r]), nb[None, :], tie)[0])
                if c < nb.size or nb.size >= last:
                    counts[int(r)] = c
                else:
                    still.append(int(r))
            for r, c in counts.items():
                out[np.searchsorted(rows, r)] = c
            if not still:
                break
            still_arr = np.array(still, dtype=int)
            targets = np.array([min(2 * self.neighbors(r).size, last) for r in still])
            for k in np.unique(targets):
                group = still_arr[targets == k]
                _, idx = query_neighbors(self.tree, self.X, group, int(k))
                for r, nb in zip(group, idx):
                    self._long[int(r)] = nb
            pending = still_arr
        return out


def _merge_new_points(
    dist: np.ndarray, idx: np.ndarray, X: np.ndarray, m_old: int, k: int, chunk: int = 2048
) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` nearest of (old list + rows ``m_old:`` of ``X``) for each old row, nearest first."""
    new = X[m_old:]
    new_ids = np.arange(m_old, X.shape[0])
    out_d, out_i = np.empty((m_old, k)), np.empty((m_old, k), dtype=idx.dtype)
    for s in range(0, m_old, chunk):
        rows = slice(s, min(s + chunk, m_old))
        d_new = np.sqrt(((X[rows, None, :] - new[None, :, :]) ** 2).sum(axis=2))
        cand_d = np.concatenate([dist[rows], d_new], axis=1)
        cand_i = np.concatenate([idx[rows], np.broadcast_to(new_ids, d_new.shape)], axis=1)
        order = np.argsort(cand_d, axis=1, kind="stable")[:, :k]
        out_d[rows] = np.take_along_axis(cand_d, order, 1)
        out_i[rows] = np.take_along_axis(cand_i, order, 1)
    return out_d, out_i


class NeighborCache:
    """The last :class:`Neighborhoods` built, reused when the next point set extends it.

    For a monitor analysing a growing archive every generation: cleaned archive
    rows keep their order and new points come last, so only the new rows need
    a k-d tree query (a repeated evaluation that moves an old row's mean, or a
    data-range normalisation that changes, makes the lists be built afresh).

    Attributes:
        extended, rebuilt: counters, for diagnostics.
    """

    def __init__(self) -> None:
        self.last: Neighborhoods | None = None
        self.extended = 0
        self.rebuilt = 0

    def neighborhoods(self, X: np.ndarray, base_k: int) -> Neighborhoods:
        """Neighbourhoods of ``X`` with base lists of ``base_k``, from the last ones when possible."""
        nb = Neighborhoods(X, base_k=base_k) if self.last is None else self.last.extended(X, base_k=base_k)
        if nb.was_extended:
            self.extended += 1
        else:
            self.rebuilt += 1
        self.last = nb
        return nb
