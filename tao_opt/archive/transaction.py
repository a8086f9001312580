"""Nested write transactions of an archive: one storage commit, and an undo log for the in-memory state.

The :class:`~tao_opt.archive.Archive` keeps its working state in memory and
writes every change through a :class:`~tao_opt.archive.storage.Storage`. A
transaction makes both move together: the storage commits (or rolls back)
once for the outermost block, and every in-memory change logs how to undo
itself, so that an exception leaves memory and file as they were.
"""

from __future__ import annotations

import threading
from typing import Any, Callable

from tao_opt.archive.storage import Storage

__all__ = ["Transaction", "TransactionLog"]


class TransactionLog:
    """The transaction depth, the undo log and the lock of one archive.

    Args:
        storage: where the writes go.
        name: the archive's file (or "(in memory)"), for messages.
        on_undo: called after a rollback undid in-memory changes (the archive
            drops its cached arrays).
    """

    __slots__ = ("closed", "depth", "lock", "name", "on_undo", "storage", "undo")

    def __init__(self, storage: Storage, name: str, on_undo: Callable[[], None]) -> None:
        self.storage = storage
        self.name = name
        self.on_undo = on_undo
        self.lock = threading.RLock()
        self.depth = 0
        self.closed = False
        self.undo: list[Callable[[], object]] = []

    def transaction(self) -> Transaction:
        return Transaction(self)

    def log(self, undo: Callable[[], object]) -> None:
        """Remember how to undo an in-memory change of the current transaction."""
        self.undo.append(undo)

    def undo_to(self, mark: int) -> None:
        while len(self.undo) > mark:
            self.undo.pop()()
        self.on_undo()


class Transaction:
    """The context manager of :meth:`Archive.transaction` (a class, not a generator:
    it wraps every single write, so its cost counts)."""

    __slots__ = ("_level", "_log", "_mark")

    def __init__(self, log: TransactionLog) -> None:
        self._log = log

    def __enter__(self) -> None:
        log = self._log
        log.lock.acquire()
        if log.closed:
            log.lock.release()
            raise RuntimeError(f"archive {log.name} is closed; writing needs an open archive")
        self._level, self._mark = log.depth, len(log.undo)
        try:
            log.storage.begin(self._level)
        except BaseException:
            log.lock.release()
            raise
        log.depth += 1

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        log, level = self._log, self._level
        try:
            if exc_type is None:
                log.depth -= 1
                try:
                    log.storage.commit(level)
                except BaseException:
                    self._roll_back()
                    raise
            else:
                self._roll_back()
        finally:
            if level == 0:
                log.undo.clear()
            log.lock.release()

    def _roll_back(self) -> None:
        log = self._log
        log.depth = self._level
        try:
            log.storage.rollback(self._level)
        finally:
            log.undo_to(self._mark)
