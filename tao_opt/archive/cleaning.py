"""The archive's cleaned points, kept up to date as evaluations arrive.

The cleaning itself is :func:`tao_opt.topology.duplicates.merge_duplicates`
(the paper's: repeated points are one point, the mean of its evaluations).
Re-running it on the whole archive after every generation costs O(M log M)
each time; the GA needs the cleaned points at every generation (best value,
selection, the copy check of its children), so this keeps them incrementally:
new evaluations that repeat no point (the common case: the GA refuses copies)
are appended as new points in O(n log M + M) numpy work; anything else (a
repeat, a rolled-back tell, a result told late for an old candidate) falls
back to the full cleaning, so the result is always exactly what
``merge_duplicates`` gives on all rows.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from tao_opt.topology.duplicates import MergedPoints, NearIndex, merge_duplicates

__all__ = ["IncrementalCleaning"]


class IncrementalCleaning:
    """Cleaned points of a growing set of evaluated rows, with an index of them for repeat queries.

    Args:
        tol: the duplicate distance, normalised coordinates.
        normalize: user units -> normalised coordinates (a fixed affine map: the
            bound space's; a data-range normalisation would change as data
            arrives and cannot be kept incrementally).
    """

    def __init__(self, tol: float, normalize: Callable[[np.ndarray], np.ndarray]) -> None:
        self._tol = tol
        self.normalize = normalize
        self._merged: MergedPoints | None = None
        self._index: NearIndex | None = None  # every evaluated row, normalised (a repeat of any joins its group)
        self._key: tuple[int, int, int] = (-1, -1, -1)  # (rows held, rows removed, largest id) when built

    def merged(
        self, X: np.ndarray, y: np.ndarray, ids_since: Callable[[int], np.ndarray], key: tuple[int, int]
    ) -> MergedPoints:
        """The cleaned points of all evaluated rows ``(X, y)`` (id order, user units).

        ``key`` is ``(rows held, rows removed so far)`` of the
        evaluated rows, and ``ids_since(n)`` the ids of the rows appended after
        the first ``n``: when nothing was removed and every new id is larger
        than any earlier one, the earlier rows are a prefix of ``X`` and only
        the new rows need cleaning.
        """
        appended, removals = key
        done, done_removals, largest = self._key
        merged = self._merged
        if merged is not None and removals == done_removals and appended >= done:
            new_ids = ids_since(done)
            if new_ids.size == 0:
                return merged
            if new_ids.min() > largest:
                extended = self._extend(X, y, merged)
                if extended is not None:
                    self._store(extended, appended, removals, int(new_ids.max()))
                    return extended
        result = self._rebuild(X, y)
        self._store(result, appended, removals, int(ids_since(0).max()) if y.size else -1)
        return result

    def index(self) -> NearIndex:
        """Every evaluated row, normalised, for :meth:`~tao_opt.topology.duplicates.NearIndex.near` (call :meth:`merged` first)."""
        assert self._index is not None  # noqa: S101  (internal ordering)
        return self._index

    def _store(self, merged: MergedPoints, appended: int, removals: int, largest: int) -> None:
        self._merged = merged
        self._key = (appended, removals, largest)

    def _extend(self, X: np.ndarray, y: np.ndarray, merged: MergedPoints) -> MergedPoints | None:
        """``merged`` plus the rows of ``X`` after its own, or None when one of them repeats a point: lies within
        the tolerance of an evaluated row (not only of a group's mean: :func:`merge_duplicates` links rows
        one by one, so a row near any member of a group joins it) or of another new row."""
        assert self._index is not None  # noqa: S101
        start = merged.groups.size
        X_new, y_new = X[start:], y[start:]
        U_new = self.normalize(X_new)
        if self._index.near(U_new, within=True).any():
            return None
        self._index.extend(U_new)
        n, k = merged.counts.size, y_new.size
        return _frozen(MergedPoints(
            np.concatenate([merged.X, X_new]),
            np.concatenate([merged.y, y_new]),
            np.concatenate([merged.counts, np.ones(k, dtype=merged.counts.dtype)]),
            np.concatenate([merged.spread, np.zeros(k)]),
            np.concatenate([merged.groups, np.arange(n, n + k, dtype=merged.groups.dtype)]),
        ))  # fmt: skip

    def _rebuild(self, X: np.ndarray, y: np.ndarray) -> MergedPoints:
        merged = merge_duplicates(self.normalize(X), y, self._tol)
        # mean of the user-unit rows of each group (normalisation is affine, so this equals
        # denormalising the merged mean, without the rounding of a round trip)
        if merged.counts.size == X.shape[0]:  # no repeats: the rows themselves
            Xm = X.copy()
        else:
            Xm = np.zeros((merged.counts.size, X.shape[1]))
            with np.errstate(over="ignore"):
                np.add.at(Xm, merged.groups, X)
            Xm /= np.maximum(merged.counts, 1)[:, None]
            over = ~np.isfinite(Xm).all(axis=1)
            if over.any():
                # a sum of k rows beyond fmax / k overflowed: the group's first row plus the mean of the
                # offsets from it (equal rows give that row exactly)
                first = np.full(merged.counts.size, X.shape[0], dtype=np.int64)
                np.minimum.at(first, merged.groups, np.arange(X.shape[0]))
                offsets = np.zeros_like(Xm)
                np.add.at(offsets, merged.groups, X - X[first][merged.groups])
                exact = X[first] + offsets / np.maximum(merged.counts, 1)[:, None]
                Xm[over] = exact[over]
        self._index = NearIndex(X.shape[1], self._tol, self.normalize(X))
        return _frozen(MergedPoints(Xm, merged.y, merged.counts, merged.spread, merged.groups))


def _frozen(merged: MergedPoints) -> MergedPoints:
    for array in (merged.X, merged.y, merged.counts, merged.spread, merged.groups):
        array.setflags(write=False)
    return merged
