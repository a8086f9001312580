"""The archive of every candidate asked and every result told."""

from __future__ import annotations

import json
import logging
import math
import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tao_opt.analysis import analyze as _analyze
from tao_opt.archive.cleaning import IncrementalCleaning
from tao_opt.archive.csvio import parse_csv, write_csv
from tao_opt.archive.evaluated import EvaluatedRows
from tao_opt.archive.locking import is_archive_file
from tao_opt.archive.record import EVALUATED, FAILED, PENDING, STATUSES, Record
from tao_opt.archive.storage import MemoryStorage, SQLiteStorage, Storage, loads_stored
from tao_opt.archive.transaction import Transaction, TransactionLog
from tao_opt.evaluation import MAX_OBJECTIVE_MAGNITUDE
from tao_opt.report import TopologyReport
from tao_opt.space import SearchSpace
from tao_opt.topology.duplicates import DEFAULT_DUPLICATE_TOL, MergedPoints, close_pairs
from tao_opt.validation import check_file_path

__all__ = ["Archive"]

logger = logging.getLogger("tao_opt.archive")


class Archive:
    """Every candidate ever asked and every result told, optionally in a SQLite file.

    Args:
        path: None (the default) keeps the archive in memory only; a file path
            keeps it in a SQLite file (created when missing, resumed when it
            exists: all its records, metadata, history and space are loaded).
        space: the search space; bound with :meth:`bind_space` (stored in the file).
        duplicate_tol: points closer than this (Euclidean distance in normalised
            coordinates) are one point in :meth:`points` / :meth:`cleaned`.
        durable: SQLite only. False (default): ``synchronous=NORMAL`` in WAL
            mode; a crash or SIGKILL of the process loses nothing committed,
            a power loss may lose the last transactions. True:
            ``synchronous=FULL``, every commit survives power loss (slower).

        read_only: SQLite only: open an existing file for reading (no lock is
            taken, nothing is written; writes raise ``RuntimeError``).

    Every write (``add_candidates``, ``set_value``...) is committed on its own,
    unless inside :meth:`transaction`. All methods are thread-safe (one
    re-entrant lock). A file has one writer: the first write takes an
    exclusive advisory lock (``flock``) on ``<file>.lock`` and a writer row
    (pid, host, random token) in the file, checked at every write
    transaction; a second Archive writing the file, in this process or
    another, gets :class:`~tao_opt.archive.locking.ArchiveLockedError` at its
    first write, as does an Archive whose file another writer changed since it
    was opened. A killed writer's lock is free at once and its row is
    reclaimed. Readers (``read_only=True``) never block a writer.

    Raises:
        ValueError: ``duplicate_tol`` negative or not finite; the file is not a
            tao-opt archive, is damaged or holds a malformed row (named), or
            has an unknown schema version; ``space`` differs from the space
            stored in the file; ``path`` is a folder, names no file, or is
            ``":memory:"`` (use no path for an archive in memory).
        FileNotFoundError: the folder of ``path`` does not exist.
        ArchiveLockedError: (a RuntimeError) another writer holds the file.
    """

    def __init__(
        self,
        path: str | Path | None = None,
        *,
        space: SearchSpace | None = None,
        duplicate_tol: float = DEFAULT_DUPLICATE_TOL,
        durable: bool = False,
        read_only: bool = False,
    ) -> None:
        try:
            tol = float(duplicate_tol)
        except (TypeError, ValueError, OverflowError):  # OverflowError: an int beyond float64 (10**400)
            raise ValueError(f"duplicate_tol must be a finite number >= 0, got {duplicate_tol!r}") from None
        if isinstance(duplicate_tol, bool) or not (math.isfinite(tol) and tol >= 0):
            raise ValueError(f"duplicate_tol must be a finite number >= 0, got {duplicate_tol!r}")
        if space is not None and not isinstance(space, SearchSpace):
            raise TypeError(f"space must be a SearchSpace or None, got {type(space).__name__}")
        if path is not None and not isinstance(path, (str, os.PathLike)):
            raise TypeError(
                f"path must be a file path (str or os.PathLike) or None, got {type(path).__name__} {path!r}"
            )
        if path is not None:
            path = check_file_path(path, "path")
            if str(path) == ":memory:":  # after normalisation: "./:memory:" and a PathLike are caught too
                raise ValueError(
                    "path ':memory:' would be SQLite's in-memory database, which a reopened archive cannot "
                    "find; use Archive() (no path) for an archive in memory"
                )
        if not isinstance(read_only, bool) or (read_only and path is None):
            raise ValueError(f"read_only must be True or False, and True needs a path; got {read_only!r}")
        self.duplicate_tol = tol
        self.path = None if path is None else Path(path)
        self._storage: Storage = (
            MemoryStorage() if path is None else SQLiteStorage(path, durable=durable, read_only=read_only)
        )
        self._log = TransactionLog(self._storage, "(in memory)" if path is None else repr(str(path)), self._undone)
        self._lock = self._log.lock
        self._version = 0  # of the evaluated data: the key of the cached arrays
        self._cache: dict[str, tuple[int, Any]] = {}
        self._cleaning: IncrementalCleaning | None = None
        self._cleaning_space: SearchSpace | None = None
        try:
            self._load()
            if space is not None:
                self.bind_space(space)
        except Exception:
            self._storage.close()
            raise

    def _load(self) -> None:
        state = self._storage.load()
        self._records: list[Record] = state.records
        self._by_status: dict[str, dict[int, None]] = {status: {} for status in STATUSES}
        for r in self._records:
            self._by_status[r.status][r.id] = None
        self._space = None if state.space is None else _stored_space(state.space, self.path)
        self._dim = self._space.dim if self._space is not None else (self._records[0].x.size if self._records else None)
        self._evaluated = EvaluatedRows(self._dim)
        for r in self._records:
            if r.status == EVALUATED:
                self._evaluated.add(r.id, r.x, _evaluated_value(r))
        self._meta: dict[str, str] = state.meta
        self._history: list[str] = state.history
        if self._records:
            logger.info(
                "resumed archive %s: %d records (%d evaluated, %d failed, %d pending)",
                self.path, len(self._records), self.n_evaluated, self.n_failed, self.n_pending,
            )  # fmt: skip

    # ------------------------------------------------------------------ context, transactions

    def __enter__(self) -> Archive:  # noqa: PYI034  (Self needs Python 3.11)
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the file; later writes raise ``RuntimeError``, reads keep working.

        Committed data is on disk already. Closing twice is harmless.
        """
        with self._lock:
            self._log.closed = True
            self._storage.close()

    def transaction(self) -> Transaction:
        """All writes inside are one commit; on an exception they are all undone.

        Use as ``with archive.transaction(): ...``. Nestable: an inner
        transaction joins the outer one (a savepoint), so nothing is committed
        before the outermost block ends. An exception escaping a block undoes
        that block's writes, in the file and in memory, and is re-raised; the
        enclosing block may catch it and go on. The lock is held for the whole
        block: other threads wait.

        Raises:
            RuntimeError: the archive is closed.
        """
        return Transaction(self._log)

    def _undone(self) -> None:
        self._version += 1

    def _changed(self, undo: Callable[[], object], *, data: bool) -> None:
        """Log ``undo`` for a rollback; ``data``: the evaluated points or the space changed."""
        self._log.undo.append(undo)
        if data:
            self._version += 1

    # ------------------------------------------------------------------ space

    @property
    def space(self) -> SearchSpace | None:
        """The bound search space, or None."""
        return self._space

    def bind_space(self, space: SearchSpace) -> None:
        """Bind ``space`` to the archive and store it in the file.

        Binding the same space again does nothing.

        Raises:
            TypeError: ``space`` is not a SearchSpace.
            ValueError: the archive has a different space (the message names
                what differs), or holds points with another number of coordinates.
        """
        if not isinstance(space, SearchSpace):
            raise TypeError(f"space must be a SearchSpace, got {type(space).__name__}")
        with self._lock:
            if self._space is not None:
                if self._space != space:
                    difference = _space_difference(self._space, space)
                    raise ValueError(f"cannot bind a different space to this archive: {difference}")
                return
            if self._dim is not None and self._dim != space.dim:
                raise ValueError(
                    f"space has {space.dim} parameters but the archive holds points with {self._dim} coordinates"
                )
            with self.transaction():
                old_dim = self._dim
                self._storage.put_space(json.dumps(space.to_dict()))
                self._space, self._dim = space, space.dim
                self._changed(lambda: self._restore_space(old_dim), data=True)

    def _restore_space(self, dim: int | None) -> None:
        self._space, self._dim = None, dim

    # ------------------------------------------------------------------ writing records

    def add_candidates(self, xs: Any, generation: int, source: str = "ga", *, asked: int = 0) -> list[int]:
        """Add candidates (status pending) and return their ids.

        Args:
            xs: parameters, user units, shape ``(M, N)`` (or ``(N,)`` for one).
                Points outside the bounds are accepted (the archive records
                what was evaluated; keeping points in bounds is the optimizer's job).
            generation: the generation that produced them.
            source: who produced them.
            asked: the first ``asked`` candidates are handed out at once: their
                ask time is set now, as :meth:`mark_asked` would (one write
                instead of two).

        Raises:
            ValueError: wrong number of coordinates or non-finite coordinates,
                ``asked`` not an integer in ``[0, len(xs)]``.
        """
        X = self._check_xs(xs)
        generation, source = _check_int(generation, "generation"), _check_source(source)
        asked = _check_int(asked, "asked")
        if not 0 <= asked <= X.shape[0]:
            raise ValueError(f"asked must be between 0 and the number of candidates {X.shape[0]}, got {asked}")
        now = time.time()
        with self._lock:
            records = Record.batch(
                len(self._records),
                X,
                generation=generation,
                status=PENDING,
                source=source,
                created_time=now,
                ask_time=[now] * asked + [None] * (X.shape[0] - asked),
            )
            self._insert_records(records)
        return [r.id for r in records]

    def add_evaluated(self, xs: Any, values: Any, generation: int = -1, source: str = "prior") -> list[int]:
        """Add already evaluated points (prior data, a DOE, another method's results).

        Their ``ask_time`` is None (never asked); ``tell_time`` and
        ``created_time`` are now.

        Raises:
            ValueError: bad ``xs`` (see :meth:`add_candidates`); ``values`` not one
                finite number of magnitude at most 1e150 per point.
        """
        X = self._check_xs(xs)
        y = _float_array(values, "values").reshape(-1)
        if y.size != X.shape[0]:
            raise ValueError(f"values must hold one number per point: got {y.size} values for {X.shape[0]} points")
        bad = np.flatnonzero(~(np.abs(y) <= MAX_OBJECTIVE_MAGNITUDE))  # NaN fails the comparison too
        if bad.size:
            raise ValueError(
                f"values must be finite numbers of magnitude at most {MAX_OBJECTIVE_MAGNITUDE:g}, "
                f"got {float(y[bad[0]])!r} at index {bad[0]}"
            )
        generation, source = _check_int(generation, "generation"), _check_source(source)
        now = time.time()
        return self._append([
            {"x": x, "generation": generation, "status": EVALUATED, "value": float(v), "source": source,
             "tell_time": now, "created_time": now}
            for x, v in zip(X, y)
        ])  # fmt: skip

    def mark_asked(self, ids: int | Sequence[int], when: float | None = None) -> None:
        """Record that pending candidates were handed out for evaluation, at ``when`` (default now).

        Marking again (a re-ask after a lost worker) overwrites the ask time.

        Raises:
            KeyError: an unknown id.
            ValueError: a candidate that is not pending (nothing is changed).
        """
        id_list = [ids] if isinstance(ids, (int, np.integer)) else list(ids)
        when = _check_time(when)
        with self.transaction():
            for rid in id_list:
                self._replace(self._pending(rid, "mark_asked"), ask_time=when)

    def set_value(self, id: int, value: float, when: float | None = None) -> None:
        """Record the value of pending candidate ``id``: pending -> evaluated.

        Args:
            id: the record id.
            value: the objective value, a finite float of magnitude at most 1e150
                (``MAX_OBJECTIVE_MAGNITUDE``, as tell takes it).
            when: tell time, seconds since the epoch (default now).

        Raises:
            KeyError: unknown id.
            ValueError: ``value`` not a finite number of magnitude at most 1e150, or the
                record is not pending (the message names the id and its status); the
                archive is unchanged.
        """
        number = _check_value(value)
        when = _check_time(when)
        with self.transaction():
            self._replace(self._pending(id, "set_value"), status=EVALUATED, value=number, tell_time=when)

    def set_failed(self, id: int, reason: str, when: float | None = None) -> None:
        """Record that pending candidate ``id`` failed: pending -> failed.

        Raises:
            KeyError: unknown id.
            ValueError: the record is not pending (the archive is unchanged).
        """
        when = _check_time(when)
        with self.transaction():
            self._replace(self._pending(id, "set_failed"), status=FAILED, reason=str(reason), tell_time=when)

    def add_records(self, records: Sequence[Record]) -> None:
        """Append complete records, e.g. parsed from a table (:func:`tao_opt.archive.csvio.parse_csv`).

        Each must be a :class:`Record` whose id continues the sequence
        (``len(archive)``, ``len(archive) + 1``, ...), with finite coordinates
        of the archive's dimension, a finite value of magnitude at most 1e150 when evaluated and none
        otherwise. All or none are added (one commit).

        Raises:
            TypeError: an element is not a Record.
            ValueError: a record breaks one of the rules above (its id is named).
        """
        records = list(records)
        with self._lock:
            dim = self._dim
            for i, r in enumerate(records, start=len(self._records)):
                if not isinstance(r, Record):
                    raise TypeError(f"records must be Record objects, got {type(r).__name__} at position {i}")
                if type(r.id) is not int or r.id != i:
                    raise ValueError(f"record ids must continue the archive's sequence: expected id {i}, got {r.id!r}")
                if r.x.ndim != 1 or r.x.size == 0 or (dim is not None and r.x.size != dim):
                    raise ValueError(f"record {r.id}: x has shape {r.x.shape}, expected ({dim or 'N >= 1'},)")
                if not np.isfinite(r.x).all():
                    raise ValueError(f"record {r.id}: x holds a non-finite coordinate {r.x.tolist()}")
                if r.status not in STATUSES:
                    raise ValueError(f"record {r.id}: unknown status {r.status!r}")
                if (r.status == EVALUATED) != (r.value is not None) or (
                    r.value is not None and not (isinstance(r.value, float) and abs(r.value) <= MAX_OBJECTIVE_MAGNITUDE)
                ):
                    raise ValueError(
                        f"record {r.id}: a {r.status} record with value {r.value!r} (an evaluated record needs "
                        f"a finite value of magnitude at most {MAX_OBJECTIVE_MAGNITUDE:g})"
                    )
                dim = r.x.size
            self._insert_records(records)

    def _insert_records(self, records: Sequence[Record]) -> None:
        """Append complete, checked records (ids continue the sequence): new candidates, prior data, imports."""
        with self.transaction():
            self._storage.insert(records)
            old_dim, count = self._dim, len(records)
            evaluated = False
            for r in records:
                self._records.append(r)
                self._by_status[r.status][r.id] = None
                if r.status == EVALUATED:
                    self._evaluated.add(r.id, r.x, _evaluated_value(r))
                    evaluated = True
            if records:
                self._dim = records[-1].x.size
                self._changed(lambda: self._pop(count, old_dim), data=evaluated)

    def _append(self, fields: list[dict[str, Any]]) -> list[int]:
        with self._lock:
            start = len(self._records)
            records = [Record(id=start + i, **f) for i, f in enumerate(fields)]
            self._insert_records(records)
            return [r.id for r in records]

    def _pop(self, count: int, dim: int | None) -> None:
        for _ in range(count):
            record = self._records.pop()
            del self._by_status[record.status][record.id]
            if record.status == EVALUATED:
                self._evaluated.remove(record.id)
        self._dim = dim

    def _replace(self, old: Record, **changes: Any) -> None:
        new = old.evolve(**changes)
        self._storage.update(new)
        self._put(new)
        self._changed(lambda: self._put(old), data=EVALUATED in (old.status, new.status))

    def _put(self, record: Record) -> None:
        previous = self._records[record.id]
        del self._by_status[previous.status][record.id]
        self._by_status[record.status][record.id] = None
        self._records[record.id] = record
        if previous.status == EVALUATED:
            self._evaluated.remove(record.id)
        if record.status == EVALUATED:
            self._evaluated.add(record.id, record.x, _evaluated_value(record))

    def _pending(self, id: Any, action: str) -> Record:
        record = self.record(id)
        if record.status != PENDING:
            raise ValueError(f"{action}: record {record.id} is {record.status}, only a pending record can change")
        return record

    def _check_xs(self, xs: Any) -> np.ndarray:
        if self._space is not None:
            return self._space.check_points(xs, argument="xs")
        try:
            X = np.asarray(xs, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"xs must be numbers of shape (M, N), got {xs!r}") from None
        if X.ndim == 1:
            X = X[None, :]
        if X.ndim != 2 or X.shape[1] == 0 or (self._dim is not None and X.shape[1] != self._dim):
            expected = "N >= 1" if self._dim is None else self._dim
            raise ValueError(f"xs must have shape (M, {expected}), got {np.shape(xs)}")
        if not np.isfinite(X).all():
            row, col = np.argwhere(~np.isfinite(X))[0]
            raise ValueError(f"xs: coordinate {col} of row {row} is {X[row, col]}; it must be finite")
        return X

    # ------------------------------------------------------------------ meta and history

    def set_meta(self, key: str, value: Any) -> None:
        """Store a JSON-serialisable ``value`` under ``key`` (replacing an older one).

        numpy scalars and arrays are converted (``.item()``, ``.tolist()``).

        Raises:
            ValueError: ``key`` is not a non-empty string.
            TypeError: ``value`` is not JSON-serialisable (the key is named).
        """
        if not isinstance(key, str) or not key:
            raise ValueError(f"key must be a non-empty string, got {key!r}")
        text = _to_json(value, f"set_meta({key!r})")
        with self.transaction():
            self._storage.put_meta(key, text)
            old = self._meta.get(key)
            self._meta[key] = text
            self._changed(lambda: self._restore_meta(key, old), data=False)

    def _restore_meta(self, key: str, old: str | None) -> None:
        if old is None:
            del self._meta[key]
        else:
            self._meta[key] = old

    def get_meta(self, key: str, default: Any = None) -> Any:
        """The value stored under ``key`` (a fresh copy), or ``default``."""
        text = self._meta.get(key)
        return (
            default if text is None else loads_stored(text, f"archive {self.path or '(in memory)'}: meta key {key!r}")
        )

    def meta_keys(self) -> list[str]:
        """The keys set with :meth:`set_meta`."""
        return list(self._meta)

    def append_history(self, row: Mapping[str, Any]) -> None:
        """Append a per-generation diagnostic row (a JSON-serialisable mapping).

        Raises:
            TypeError: ``row`` is not a mapping or not JSON-serialisable.
        """
        if not isinstance(row, Mapping):
            raise TypeError(f"row must be a mapping (dict), got {type(row).__name__}")
        text = _to_json(dict(row), "append_history")
        with self.transaction():
            self._storage.append_history(len(self._history), text)
            self._history.append(text)
            self._changed(self._history.pop, data=False)

    def history(self) -> list[dict[str, Any]]:
        """The rows appended with :meth:`append_history`, oldest first (fresh copies)."""
        where = f"archive {self.path or '(in memory)'}: history row"
        return [loads_stored(text, f"{where} {i}") for i, text in enumerate(self._history)]

    # ------------------------------------------------------------------ reading

    def __len__(self) -> int:
        return len(self._records)

    def __repr__(self) -> str:
        where = "memory" if self.path is None else str(self.path)
        return (
            f"Archive({where}: {len(self)} records, {self.n_evaluated} evaluated, "
            f"{self.n_failed} failed, {self.n_pending} pending)"
        )

    @property
    def n_evaluated(self) -> int:
        """Number of evaluated records."""
        return len(self._by_status[EVALUATED])

    @property
    def n_failed(self) -> int:
        """Number of failed records."""
        return len(self._by_status[FAILED])

    @property
    def n_pending(self) -> int:
        """Number of pending records (created or asked, not told)."""
        return len(self._by_status[PENDING])

    @property
    def dim(self) -> int | None:
        """Number of parameters, None while unknown (no space, no record)."""
        return self._dim

    def record(self, id: int) -> Record:
        """The record with this id.

        Raises:
            KeyError: no record has this id.
        """
        if type(id) is int and 0 <= id < len(self._records):  # fast path for the common case
            return self._records[id]
        if (
            isinstance(id, (bool, np.bool_))
            or not isinstance(id, (int, np.integer))
            or not 0 <= id < len(self._records)
        ):
            raise KeyError(f"no record with id {id!r} (the archive holds ids 0..{len(self._records) - 1})")
        return self._records[int(id)]

    def records(self, status: str | None = None, source: str | None = None) -> list[Record]:
        """Records in id order, optionally only those with this status and/or source.

        Selecting by status costs O(k log k) for k matching records (an index
        is kept), so ``records(status="pending")`` stays cheap on large archives.

        Raises:
            ValueError: unknown ``status``.
        """
        if status is not None and status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES} or None, got {status!r}")
        with self._lock:
            if status is None:
                chosen: Iterable[Record] = self._records
            else:
                chosen = (self._records[i] for i in sorted(self._by_status[status]))
            return [r for r in chosen if source is None or r.source == source]

    def evaluated_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(X, y)`` of all evaluated records in id order, raw (no merging), user units.

        Cached until the next write; the arrays are read-only. ``X`` has shape
        ``(M, N)`` (``(0, N)``, or ``(0, 0)`` while the dimension is unknown).
        """
        return self._cached("evaluated", self._build_evaluated)

    def cleaned(self) -> MergedPoints:
        """Evaluated records with duplicates merged, as in the paper's data cleaning.

        Points within ``duplicate_tol`` of each other in normalised coordinates
        are one point whose value is the mean of its evaluations; ``counts`` and
        ``spread`` (sample std, ddof=1) of the repeats are kept. Normalisation
        uses the bound space, else each coordinate's data range over the
        evaluated points (a zero range counts as 1). ``X`` is in user units (the
        mean of the merged rows). ``groups`` maps each row of
        :meth:`evaluated_arrays` to its merged point. Failed and pending
        records never enter. Cached until the next write.
        """
        return self._cached("cleaned", self._build_cleaned)

    def repeats(self, xs: Any, *, rows: Sequence[int] | np.ndarray | None = None) -> np.ndarray:
        """For each row of ``xs`` (user units): would it repeat an evaluated point, or an earlier row?

        "Repeat" is the cleaning's notion: within ``duplicate_tol`` in
        normalised coordinates. The GA asks this before handing out children,
        so that no expensive evaluation is spent on a copy. Returns a boolean
        array of length ``len(xs)``.

        Args:
            xs: the points, shape ``(n, N)``.
            rows: compare only these rows with the evaluated points (default
                all); the others are taken to repeat none (the caller asked
                before and changed only ``rows`` since). Every row is still
                compared with the earlier rows of ``xs``.

        Raises:
            ValueError: wrong number of coordinates or non-finite coordinates;
                ``rows`` not indices of ``xs``.
        """
        U = self._check_xs(xs)
        check = np.arange(len(U)) if rows is None else np.asarray(rows)
        if check.ndim != 1 or (
            check.size and (check.dtype.kind not in "iu" or check.min() < 0 or check.max() >= len(U))
        ):
            raise ValueError(f"rows must be indices of the {len(U)} rows of xs, got {rows!r}")
        with self._lock:  # the index must stay the one cleaned() brought up to date
            self.cleaned()
            assert self._cleaning is not None  # noqa: S101
            U = self._cleaning.normalize(U)
            found = np.zeros(len(U), dtype=bool)
            found[close_pairs(U, self.duplicate_tol)[:, 1]] = True  # the later of two rows that coincide
            found[check] |= self._cleaning.index().near(U[check])
        return found

    def points(self) -> tuple[np.ndarray, np.ndarray]:
        """The cleaned ``(X, y)`` of :meth:`cleaned`, user units."""
        merged = self.cleaned()
        return merged.X, merged.y

    def _cached(self, name: str, build: Callable[[], Any]) -> Any:
        with self._lock:
            hit = self._cache.get(name)
            if hit is not None and hit[0] == self._version:
                return hit[1]
            value = build()
            self._cache[name] = (self._version, value)
            return value

    def _build_evaluated(self) -> tuple[np.ndarray, np.ndarray]:
        return self._evaluated.arrays(self._dim)

    def _build_cleaned(self) -> MergedPoints:
        X, y = self.evaluated_arrays()
        if self._space is None:  # normalised by the data range, which moves with every row: cleaned afresh
            self._cleaning = IncrementalCleaning(self.duplicate_tol, lambda A: self._normalize(A, X))
        elif self._cleaning is None or self._cleaning_space is not self._space:
            self._cleaning = IncrementalCleaning(self.duplicate_tol, self._space.normalize)
        self._cleaning_space = self._space
        return self._cleaning.merged(X, y, self._evaluated.ids_since, self._evaluated.key)

    def _normalize(self, X: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
        """The space's unit box, else the data range of ``reference`` (default ``X``; a zero range counts as 1)."""
        if self._space is not None:
            return self._space.normalize(X)
        ref = X if reference is None or reference.shape[0] == 0 else reference
        if ref.shape[0] == 0:
            return X.copy()
        low = ref.min(axis=0)
        span = ref.max(axis=0) - low
        return (X - low) / np.where(span > 0, span, 1.0)

    # ------------------------------------------------------------------ analysis and CSV

    def analyze(self, **kw: Any) -> TopologyReport:
        """Run :func:`tao_opt.analysis.analyze` on :meth:`evaluated_arrays`.

        The raw rows are passed (the analysis merges duplicates itself, with the
        archive's ``duplicate_tol``, and so sees the repeat spread), with
        ``bounds=archive.space`` unless ``bounds`` is given in ``kw``. Pass ``maximize=`` yourself: the archive does not know it.

        Raises:
            whatever ``analyze`` raises (e.g. too few points).
        """
        X, y = self.evaluated_arrays()
        kw.setdefault("bounds", self._space)
        kw.setdefault("duplicate_tol", self.duplicate_tol)  # clean as points() does
        return _analyze(X, y, **kw)

    def to_csv(self, path: str | Path) -> None:
        """Write one row per record; see :func:`tao_opt.archive.csvio.write_csv`.

        Parameter names are the space's, or ``x0, x1, ...`` without a space.

        Raises:
            ValueError: ``path`` is this archive's own file or one of its companions (``-wal``, ``-shm``,
                ``-journal``, ``.lock``; through links too): replacing it would destroy the run; or as
                :func:`~tao_opt.archive.csvio.write_csv`.
            FileNotFoundError: the folder of ``path`` does not exist.
        """
        if self.path is not None and is_archive_file(path, self.path):
            raise ValueError(
                f"path {str(path)!r} is this archive's own file {str(self.path)!r} or one of its companion files; "
                "give another file name for the CSV"
            )
        with self._lock:
            names = list(self._space.names) if self._space is not None else [f"x{i}" for i in range(self._dim or 0)]
            write_csv(path, self.records(), names)

    @classmethod
    def from_csv(
        cls,
        path: str | Path,
        *,
        objective: str = "value",
        params: Sequence[str] | None = None,
        space: SearchSpace | None = None,
        path_out: str | Path | None = None,
        status_column: str = "status",
        duplicate_tol: float = DEFAULT_DUPLICATE_TOL,
    ) -> Archive:
        """Load a table of evaluations into a new archive; see :func:`tao_opt.archive.csvio.parse_csv`.

        Args:
            path_out: None for an in-memory archive, or a SQLite file (new or
                empty) to hold the loaded records.
            duplicate_tol: passed to the new archive.

        Raises:
            FileNotFoundError: ``path`` does not exist.
            ValueError: see ``parse_csv`` (the file, line and column are
                named); ``path_out`` already holds records.
        """
        records = parse_csv(path, objective=objective, params=params, space=space, status_column=status_column)
        archive = cls(path_out, space=space, duplicate_tol=duplicate_tol)
        try:
            if len(archive):
                raise ValueError(f"path_out {str(path_out)!r} already holds {len(archive)} records; give a new file")
            archive.add_records(records)
        except BaseException:
            archive.close()
            raise
        logger.info("loaded %d records (%d evaluated) from %s", len(archive), archive.n_evaluated, path)
        return archive


def _stored_space(text: str, path: Path | None) -> SearchSpace:
    where = f"archive {str(path)!r}: the stored space"
    data = loads_stored(text, where)
    try:
        return SearchSpace.from_dict(data)
    except (TypeError, ValueError, KeyError, AttributeError) as exc:
        raise ValueError(f"{where} is not a valid search space ({exc})") from None


def _evaluated_value(record: Record) -> float:
    """The value of an evaluated record (a Record with status evaluated always has one)."""
    if record.value is None:
        raise ValueError(f"record {record.id} is evaluated but has no value")
    return record.value


def _float_array(values: Any, argument: str) -> np.ndarray:
    if isinstance(values, (str, bytes)) or np.asarray(values).dtype.kind in "mMUSb":
        raise ValueError(f"{argument} must be numbers, got {values!r}")
    try:
        return np.asarray(values, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{argument} must be finite numbers, got {values!r}") from None


def _space_difference(old: SearchSpace, new: SearchSpace) -> str:
    if old.names != new.names:
        return f"parameter names differ: archive has {list(old.names)}, given {list(new.names)}"
    for i, name in enumerate(old.names):
        for label, a, b in (("lower", old.lower[i], new.lower[i]), ("upper", old.upper[i], new.upper[i])):
            a, b = float(a), float(b)
            if a != b:
                return f"{label} bound of {name!r} differs: archive has {a!r}, given {b!r}"
    return "the spaces differ"  # pragma: no cover  (equality is names + bounds)


def _check_int(value: Any, argument: str) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{argument} must be an integer, got {value!r}")  # noqa: TRY004  (1.5 is a bad value)
    if not -(2**63) <= int(value) < 2**63:  # what SQLite (and a JSON reader) can store
        raise ValueError(f"{argument} must fit a 64-bit integer, got {value!r}")
    return int(value)


def _check_source(source: Any) -> str:
    if not isinstance(source, str) or not source:
        raise ValueError(f"source must be a non-empty string, got {source!r}")
    return source


def _check_value(value: Any) -> float:
    """A value the archive may store: finite, of magnitude at most MAX_OBJECTIVE_MAGNITUDE (as tell)."""
    if type(value) is float and abs(value) <= MAX_OBJECTIVE_MAGNITUDE:
        return value
    if isinstance(value, (bool, np.bool_, str, bytes, np.timedelta64, np.datetime64)) or (
        isinstance(value, np.ndarray) and value.dtype.kind not in "iuf"
    ):
        raise ValueError(f"value must be a finite number, got {value!r}")  # noqa: TRY004  (one error type for bad values)
    try:
        number = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"value must be a finite number, got {value!r}") from None
    if not abs(number) <= MAX_OBJECTIVE_MAGNITUDE:
        raise ValueError(
            f"value must be a finite number of magnitude at most {MAX_OBJECTIVE_MAGNITUDE:g}, got {number!r} "
            "(tell such results as failures)"
        )
    return number


def _check_time(when: Any) -> float:
    if when is None:
        return time.time()
    if type(when) is float and math.isfinite(when):
        return when
    if isinstance(when, (bool, np.bool_, str, bytes, np.timedelta64, np.datetime64)):
        raise ValueError(f"when must be a time in seconds since the epoch, got {when!r}")
    try:
        number = float(when)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"when must be a time in seconds since the epoch, got {when!r}") from None
    if not math.isfinite(number):
        raise ValueError(f"when must be a finite time in seconds since the epoch, got {when!r}")
    return number


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def _to_json(value: Any, where: str) -> str:
    try:
        return json.dumps(value, default=_json_default)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{where}: value is not JSON-serialisable ({exc})") from None
