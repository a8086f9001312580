"""Growing arrays of the evaluated records, so that reading them is O(M) numpy, not O(M) Python."""

from __future__ import annotations

import numpy as np

__all__ = ["EvaluatedRows"]


class EvaluatedRows:
    """The ``(id, x, value)`` of every evaluated record, kept in amortised O(1) per change.

    The archive rebuilt these arrays from its record list at each read, a
    Python loop over all records that dominated the optimizer's per-generation
    bookkeeping on long runs. Rows are appended in the order records become
    evaluated (results arrive in any order) and sorted by id only when read.
    """

    def __init__(self, dim: int | None) -> None:
        self._dim = dim
        self._n = 0
        self._removals = 0
        self._ids = np.zeros(0, dtype=np.int64)
        self._X = np.zeros((0, dim or 0))
        self._y = np.zeros(0)

    def __len__(self) -> int:
        return self._n

    @property
    def key(self) -> tuple[int, int]:
        """``(rows held, rows removed so far)``: unchanged removals mean the rows only grew by appends."""
        return self._n, self._removals

    def ids_since(self, n: int) -> np.ndarray:
        """Ids of the rows appended after the first ``n`` held (valid while no row was removed since)."""
        return self._ids[n : self._n]

    def add(self, record_id: int, x: np.ndarray, value: float) -> None:
        """Append one evaluated record."""
        if self._dim is None:
            self._dim = x.size
            self._X = np.zeros((0, self._dim))
        if self._n == self._ids.size:
            self._grow(max(64, 2 * self._n))
        self._ids[self._n] = record_id
        self._X[self._n] = x
        self._y[self._n] = value
        self._n += 1

    def remove(self, record_id: int) -> None:
        """Drop the row of ``record_id`` (a rolled-back tell; rare, so O(M))."""
        (where,) = np.flatnonzero(self._ids[: self._n] == record_id)
        keep = np.arange(self._n) != where
        n = self._n - 1
        self._ids[:n] = self._ids[: self._n][keep]
        self._X[:n] = self._X[: self._n][keep]
        self._y[:n] = self._y[: self._n][keep]
        self._n = n
        self._removals += 1

    def arrays(self, dim: int | None) -> tuple[np.ndarray, np.ndarray]:
        """Fresh read-only ``(X, y)`` in id order; ``X`` has shape ``(M, dim)``."""
        ids = self._ids[: self._n]
        if self._n > 1 and np.any(ids[1:] < ids[:-1]):
            order = np.argsort(ids, kind="stable")
            X, y = self._X[: self._n][order], self._y[: self._n][order]
        else:
            X, y = self._X[: self._n].copy(), self._y[: self._n].copy()
        X = X.reshape(self._n, dim or (self._dim or 0))
        X.setflags(write=False)
        y.setflags(write=False)
        return X, y

    def _grow(self, capacity: int) -> None:
        ids, X, y = self._ids, self._X, self._y
        self._ids = np.zeros(capacity, dtype=np.int64)
        self._X = np.zeros((capacity, self._dim or 0))
        self._y = np.zeros(capacity)
        self._ids[: self._n], self._X[: self._n], self._y[: self._n] = ids[: self._n], X[: self._n], y[: self._n]
