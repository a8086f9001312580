"""Where an archive keeps its rows: in memory only, or in a SQLite file.

The :class:`~tao_opt.archive.Archive` holds the working state in memory and
writes every change through a :class:`Storage`; this module is the only place
that knows SQL. Nothing is pickled: parameters, metadata and history rows are
JSON text, so that opening an archive file from someone else cannot run code.
"""

from __future__ import annotations

import json
import logging
import math
import sqlite3
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tao_opt.archive.locking import ArchiveLockedError, WriterIdentity, WriterLock, describe_holder, writer_alive
from tao_opt.archive.record import EVALUATED, STATUSES, Record
from tao_opt.evaluation import MAX_OBJECTIVE_MAGNITUDE

__all__ = [
    "BUSY_TIMEOUT",
    "FORMAT_NAME",
    "SCHEMA_VERSION",
    "MemoryStorage",
    "SQLiteStorage",
    "Storage",
    "StoredState",
    "loads_stored",
]

logger = logging.getLogger("tao_opt.archive")

#: Version of the SQLite layout written by this code; files with another version are refused.
SCHEMA_VERSION = 1
#: Marker stored in every archive file, to recognise tao-opt archives.
FORMAT_NAME = "tao-opt archive"

_RECORD_COLUMNS = "id, x, generation, status, value, reason, ask_time, tell_time, source, created_time"

_SCHEMA = """
CREATE TABLE tao_opt_info (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE records (
    id INTEGER PRIMARY KEY,
    x TEXT NOT NULL,
    generation INTEGER NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('pending', 'evaluated', 'failed')),
    value REAL,
    reason TEXT,
    ask_time REAL,
    tell_time REAL,
    source TEXT NOT NULL,
    created_time REAL
);
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE history (seq INTEGER PRIMARY KEY, row TEXT NOT NULL);
"""
#: The writer row (see :mod:`tao_opt.archive.locking`); created by the first writer of a file.
_WRITER_TABLE = (
    "CREATE TABLE IF NOT EXISTS tao_opt_writer (slot INTEGER PRIMARY KEY CHECK (slot = 0), "
    "pid INTEGER NOT NULL, host TEXT NOT NULL, token TEXT NOT NULL, since REAL NOT NULL)"
)
_COLUMNS = {
    "tao_opt_info": ["key", "value"],
    "records": [c.strip() for c in _RECORD_COLUMNS.split(",")],
    "meta": ["key", "value"],
    "history": ["seq", "row"],
}
_OPTIONAL_TABLES = {"tao_opt_writer"}
#: Seconds a write waits for SQLite's lock (held by a connection that is not a tao-opt writer).
BUSY_TIMEOUT = 5.0


@dataclass
class StoredState:
    """Everything a storage holds, as loaded when an archive is opened."""

    records: list[Record] = field(default_factory=list)
    meta: dict[str, str] = field(default_factory=dict)
    history: list[str] = field(default_factory=list)
    space: str | None = None


class Storage(ABC):
    """Persistence of archive changes; the archive calls it under its lock.

    Transaction levels: level 0 is the outermost transaction, deeper levels
    are nested savepoints. Writes outside ``begin``/``commit`` do not happen:
    the archive always wraps them.
    """

    @abstractmethod
    def load(self) -> StoredState:
        """Everything stored so far."""

    @abstractmethod
    def begin(self, level: int) -> None:
        """Start the transaction (level 0) or a savepoint (level > 0)."""

    @abstractmethod
    def commit(self, level: int) -> None:
        """Commit the transaction (level 0) or release the savepoint."""

    @abstractmethod
    def rollback(self, level: int) -> None:
        """Undo everything since :meth:`begin` of that level."""

    @abstractmethod
    def insert(self, records: Sequence[Record]) -> None:
        """Store new records."""

    @abstractmethod
    def update(self, record: Record) -> None:
        """Overwrite the stored record with the same id."""

    @abstractmethod
    def put_meta(self, key: str, text: str) -> None:
        """Store JSON text under ``key``."""

    @abstractmethod
    def append_history(self, seq: int, text: str) -> None:
        """Store history row number ``seq`` (JSON text)."""

    @abstractmethod
    def put_space(self, text: str) -> None:
        """Store the search space (JSON of ``SearchSpace.to_dict()``)."""

    def close(self) -> None:  # noqa: B027 - optional hook; most back ends hold nothing to release
        """Release resources (nothing for memory)."""


class MemoryStorage(Storage):
    """No persistence: the archive's in-memory state is all there is."""

    def load(self) -> StoredState:
        return StoredState()

    def begin(self, level: int) -> None:
        pass

    def commit(self, level: int) -> None:
        pass

    def rollback(self, level: int) -> None:
        pass

    def insert(self, records: Sequence[Record]) -> None:
        pass

    def update(self, record: Record) -> None:
        pass

    def put_meta(self, key: str, text: str) -> None:
        pass

    def append_history(self, seq: int, text: str) -> None:
        pass

    def put_space(self, text: str) -> None:
        pass


class SQLiteStorage(Storage):
    """A SQLite file in WAL mode, with one writer at a time (:mod:`tao_opt.archive.locking`).

    With ``durable=False`` (``synchronous=NORMAL``) a crash or SIGKILL of the
    process loses nothing committed; a power loss or OS crash may lose the last
    few transactions (the database stays consistent). ``durable=True``
    (``synchronous=FULL``) makes each commit survive power loss too, at the
    price of an fsync per commit. ``read_only=True`` opens an existing file
    without writing anything (no lock, no WAL switch).

    The file is checked before anything is written: only tao-opt's tables
    (with their columns) may be present, and every stored row must be
    well-formed (finite coordinates of one length, a finite value for an
    evaluated record, JSON that is not nested absurdly deep).

    Raises:
        ValueError: the file is not a tao-opt archive (a foreign SQLite file is
            never written into), is damaged, has a schema version this code
            does not know, or holds a malformed row (the record or field is named).
        FileNotFoundError: the folder of ``path`` (or, read-only, the file) does not exist.
        ArchiveLockedError: waiting for SQLite's lock timed out.
    """

    def __init__(self, path: str | Path, *, durable: bool = False, read_only: bool = False) -> None:
        self.path = Path(path)
        self.read_only = read_only
        self._name = repr(str(self.path))
        if not self.path.parent.exists():
            raise FileNotFoundError(f"archive path {self._name}: folder {str(self.path.parent)!r} does not exist")
        if read_only and not self.path.is_file():
            raise FileNotFoundError(f"archive {self._name} does not exist (read_only=True opens existing files only)")
        self._identity = WriterIdentity()
        self._lock = WriterLock(self.path, self._identity)
        self._writing = False  # the writer lock and row are ours (taken at the first write)
        self._durable = durable
        try:
            if read_only:
                self._con = sqlite3.connect(
                    f"{self.path.resolve().as_uri()}?mode=ro",
                    uri=True,
                    isolation_level=None,
                    check_same_thread=False,
                    timeout=BUSY_TIMEOUT,
                )
            else:
                # isolation_level=None: no implicit transactions; the archive issues BEGIN/COMMIT itself
                self._con = sqlite3.connect(
                    self.path, isolation_level=None, check_same_thread=False, timeout=BUSY_TIMEOUT
                )
        except sqlite3.Error as exc:
            raise ValueError(f"cannot open archive {self._name}: {exc}") from None
        try:
            with self._errors("opening"):
                self._check_or_create()
                if not read_only:
                    self._con.execute("PRAGMA journal_mode=WAL")
                    self._con.execute(f"PRAGMA synchronous={'FULL' if durable else 'NORMAL'}")
        except BaseException:
            self._con.close()
            self._lock.release()
            raise

    # ------------------------------------------------------------------ errors

    def _errors(self, doing: str) -> _SQLiteErrors:
        return _SQLiteErrors(self, doing)

    # ------------------------------------------------------------------ structure

    def _check_or_create(self) -> None:
        objects = list(self._con.execute("SELECT type, name, tbl_name FROM sqlite_master"))
        if not objects:
            if self.read_only:
                raise ValueError(f"{self._name} is not a tao-opt archive (an empty database)")
            self._claim_writer(create=True)
            return
        names = {name for kind, name, _ in objects if kind == "table"}
        foreign = sorted(
            f"{kind} {name!r}" for kind, name, table in objects
            if not (kind == "table" and (name in _COLUMNS or name in _OPTIONAL_TABLES))
            and not (kind == "index" and name.startswith("sqlite_autoindex_") and table in _COLUMNS)
        )  # fmt: skip
        if "tao_opt_info" not in names:
            raise ValueError(
                f"{self._name} is a SQLite database but not a tao-opt archive "
                f"(it holds {', '.join(foreign)} and no tao_opt_info table); it is left untouched"
            )
        if foreign:
            raise ValueError(
                f"{self._name} is not a valid tao-opt archive: it also holds {', '.join(foreign)}; it is left untouched"
            )
        info = dict(self._con.execute("SELECT key, value FROM tao_opt_info"))
        if info.get("format") != FORMAT_NAME:
            raise ValueError(f"{self._name} is not a tao-opt archive (format marker {info.get('format')!r})")
        version = info.get("schema_version")
        if version != str(SCHEMA_VERSION):
            raise ValueError(
                f"archive {self._name} has schema version {version!r}; this tao-opt reads version "
                f"{SCHEMA_VERSION} only (a newer tao-opt wrote it?)"
            )
        for table, columns in _COLUMNS.items():
            if table not in names:
                raise ValueError(f"{self._name} is not a valid tao-opt archive or is damaged: no {table} table")
            found = [row[1] for row in self._con.execute(f"PRAGMA table_info({table})")]
            if found != columns:
                raise ValueError(
                    f"{self._name} is not a valid tao-opt archive or is damaged: table {table} has "
                    f"columns {found}, expected {columns}"
                )

    def _create(self) -> None:
        # not executescript(): it would commit the open transaction first (the caller's BEGIN IMMEDIATE)
        for statement in filter(str.strip, _SCHEMA.split(";")):
            self._con.execute(statement)
        self._con.executemany(
            "INSERT INTO tao_opt_info (key, value) VALUES (?, ?)",
            [("format", FORMAT_NAME), ("schema_version", str(SCHEMA_VERSION))],
        )
        logger.info("created archive file %s (schema version %d)", self.path, SCHEMA_VERSION)

    # ------------------------------------------------------------------ the writer

    def _claim_writer(self, *, create: bool = False) -> None:
        """Take the lock and the writer row (first write); ``create``: write the schema too (own commit)."""
        self._lock.acquire()
        try:
            if create:
                self._con.execute("BEGIN IMMEDIATE")
                if list(self._con.execute("SELECT name FROM sqlite_master")):  # another process created it first
                    self._con.execute("ROLLBACK")
                    raise ArchiveLockedError(f"archive {self._name} was created by another writer at the same time")
                self._create()
            elif self._data_version != self._current_data_version():
                raise ArchiveLockedError(
                    f"archive {self._name} was changed by another writer since this Archive opened it; "
                    "its records here are stale: open the file again"
                )
            self._con.execute(_WRITER_TABLE)
            row = self._con.execute("SELECT pid, host, token, since FROM tao_opt_writer").fetchone()
            if row is not None and row[2] != self._identity.token:
                pid, host, token, since = row
                same_host = host == self._identity.host
                if not self._lock.available:  # the row guards alone
                    ended = same_host and not writer_alive(int(pid), token)
                elif self._lock.previous_token == token:  # its lock was this file's, and is free
                    ended = True
                else:  # the lock file was created again (or is a hard link's): is that writer's process gone?
                    ended = not same_host or not writer_alive(int(pid), token)
                if not ended:
                    why = ""
                    if self._lock.available:
                        why = (
                            f" (its lock file {str(self._lock.path)!r} was removed, or this is another hard link "
                            "to its file)"
                        )
                    raise ArchiveLockedError(
                        f"archive {self._name} is being written by {describe_holder(pid, host, since)}{why}; a file "
                        "has one writer at a time: close the other one, or open this one with read_only=True"
                    )
                logger.warning(
                    "archive %s: reclaiming the writer row of %s (its lock is free: that writer ended)",
                    self.path,
                    describe_holder(pid, host, since),
                )
            me = self._identity
            self._con.execute(
                "INSERT OR REPLACE INTO tao_opt_writer (slot, pid, host, token, since) VALUES (0, ?, ?, ?, ?)",
                (me.pid, me.host, me.token, me.since),
            )
            if create:
                self._con.execute("COMMIT")
        except BaseException:
            if create and self._con.in_transaction:
                self._con.execute("ROLLBACK")
            self._lock.release()
            raise
        self._writing = True

    def _current_data_version(self) -> int:
        return int(self._con.execute("PRAGMA data_version").fetchone()[0])

    def _check_writer(self) -> None:
        row = self._con.execute("SELECT pid, host, token, since FROM tao_opt_writer").fetchone()
        if row is None:  # the first transaction (with our row) was rolled back
            me = self._identity
            self._con.execute(
                "INSERT INTO tao_opt_writer (slot, pid, host, token, since) VALUES (0, ?, ?, ?, ?)",
                (me.pid, me.host, me.token, me.since),
            )
        elif row[2] != self._identity.token:
            raise ArchiveLockedError(
                f"archive {self._name}: another writer ({describe_holder(row[0], row[1], row[3])}) took the file over; "
                "this Archive writes no more"
            )

    # ------------------------------------------------------------------ loading

    def load(self) -> StoredState:
        with self._errors("reading"):
            state = self._load()
        self._data_version = self._current_data_version()
        return state

    def _load(self) -> StoredState:
        space = self._con.execute("SELECT value FROM tao_opt_info WHERE key='space'").fetchone()
        space_text = None if space is None else space[0]
        dim = None
        if space_text is not None:
            parsed = loads_stored(space_text, f"archive {self._name}: the stored space")
            names = parsed.get("names") if isinstance(parsed, dict) else None
            if not isinstance(names, list):
                raise ValueError(f"archive {self._name}: the stored space is not a search space: {space_text[:80]!r}")
            dim = len(names)
        records = []
        for i, row in enumerate(self._con.execute(f"SELECT {_RECORD_COLUMNS} FROM records ORDER BY id")):
            record = _row_to_record(row, self._name, dim)
            if record.id != i:
                raise ValueError(
                    f"archive {self._name}: record ids must run 0, 1, 2...; record {record.id} "
                    f"is stored where id {i} belongs"
                )
            dim = record.x.size
            records.append(record)
        beyond = sum(r.value is not None and abs(r.value) > MAX_OBJECTIVE_MAGNITUDE for r in records)
        if beyond:  # written before the bound: kept as stored, but no longer what tell() takes
            logger.warning(
                "archive %s: %d evaluated records hold values beyond +-%g (tell() takes such values as failures); "
                "an analysis of them may overflow",
                self._name,
                beyond,
                MAX_OBJECTIVE_MAGNITUDE,
            )
        meta = {}
        for key, text in self._con.execute("SELECT key, value FROM meta"):
            loads_stored(text, f"archive {self._name}: meta key {key!r}")
            meta[str(key)] = text
        history = []
        for seq, text in self._con.execute("SELECT seq, row FROM history ORDER BY seq"):
            if not isinstance(loads_stored(text, f"archive {self._name}: history row {seq}"), dict):
                raise ValueError(f"archive {self._name}: history row {seq} is not a JSON object")
            history.append(text)
        return StoredState(records, meta, history, space_text)

    # ------------------------------------------------------------------ transactions

    def begin(self, level: int) -> None:
        if self.read_only:
            raise RuntimeError(f"archive {self._name} is open read-only; writing needs Archive(path)")
        with self._errors("starting a write"):
            if level:
                self._con.execute(f"SAVEPOINT level{level}")
                return
            self._con.execute("BEGIN IMMEDIATE")
            try:
                if self._writing:
                    self._check_writer()
                else:
                    self._claim_writer()
            except BaseException:
                self._con.execute("ROLLBACK")
                raise

    def commit(self, level: int) -> None:
        with self._errors("committing"):
            self._con.execute("COMMIT" if level == 0 else f"RELEASE level{level}")

    def rollback(self, level: int) -> None:
        with self._errors("rolling back"):
            if level == 0:
                if self._con.in_transaction:
                    self._con.execute("ROLLBACK")
            else:
                self._con.execute(f"ROLLBACK TO level{level}")
                self._con.execute(f"RELEASE level{level}")

    def insert(self, records: Sequence[Record]) -> None:
        self._con.executemany(
            f"INSERT INTO records ({_RECORD_COLUMNS}) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            [_record_to_row(r) for r in records],
        )

    def update(self, record: Record) -> None:
        row = _record_to_row(record)
        self._con.execute(
            "UPDATE records SET x=?, generation=?, status=?, value=?, reason=?, ask_time=?, tell_time=?, "
            "source=?, created_time=? WHERE id=?",
            (*row[1:], row[0]),
        )

    def put_meta(self, key: str, text: str) -> None:
        self._con.execute("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)", (key, text))

    def append_history(self, seq: int, text: str) -> None:
        self._con.execute("INSERT INTO history (seq, row) VALUES (?, ?)", (seq, text))

    def put_space(self, text: str) -> None:
        self._con.execute("INSERT OR REPLACE INTO tao_opt_info (key, value) VALUES ('space', ?)", (text,))

    def close(self) -> None:
        if self._writing:
            try:
                if self._con.in_transaction:
                    self._con.execute("ROLLBACK")
                self._con.execute("DELETE FROM tao_opt_writer WHERE token = ?", (self._identity.token,))
            except sqlite3.Error:  # best effort: the next writer reclaims a row whose lock is free
                pass
            self._writing = False
        self._con.close()
        self._lock.release()


class _SQLiteErrors:
    """Turns SQLite's errors into ones that name the file: busy -> ArchiveLockedError, damage -> ValueError.

    A text field that does not decode as UTF-8 (a damaged page) counts as damage.
    """

    __slots__ = ("_doing", "_storage")

    def __init__(self, storage: SQLiteStorage, doing: str) -> None:
        self._storage, self._doing = storage, doing

    def __enter__(self) -> None:
        return None

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None or not issubclass(exc_type, (sqlite3.Error, UnicodeDecodeError)):
            return
        name = self._storage._name
        text = f"a text field is not UTF-8 ({exc})" if isinstance(exc, UnicodeDecodeError) else str(exc)
        if isinstance(exc, sqlite3.OperationalError) and ("locked" in text or "busy" in text):
            raise ArchiveLockedError(
                f"archive {name}: waited {BUSY_TIMEOUT:g} s for SQLite's write lock while {self._doing} and gave up; "
                f"another connection (not a tao-opt writer) holds it ({text})"
            ) from None
        if isinstance(exc, sqlite3.OperationalError) and "readonly" in text.replace(" ", "").replace("-", ""):
            raise ValueError(f"archive {name} cannot be written ({text})") from None
        raise ValueError(f"{name} is not a valid tao-opt archive or is damaged: {text} (while {self._doing})") from None


def loads_stored(text: Any, where: str) -> Any:
    """Parse stored JSON text; ``where`` names the record or field in the error.

    Raises:
        ValueError: not text, not JSON, or nested deeper than the interpreter's recursion limit.
    """
    if not isinstance(text, str):
        raise ValueError(f"{where}: expected JSON text, got {type(text).__name__}")
    try:
        return json.loads(text)
    except RecursionError:
        raise ValueError(f"{where}: JSON nested too deeply to read; the file is damaged or not tao-opt's") from None
    except ValueError as exc:
        raise ValueError(f"{where}: not valid JSON ({exc})") from None


def _record_to_row(r: Record) -> tuple:
    # json writes float repr, which round-trips float64 exactly; SQLite REAL is float64 too
    return (
        r.id, json.dumps(r.x.tolist()), r.generation, r.status, r.value, r.reason,
        r.ask_time, r.tell_time, r.source, r.created_time,
    )  # fmt: skip


def _row_to_record(row: tuple, name: str, dim: int | None) -> Record:
    rid, x, generation, status, value, reason, ask_time, tell_time, source, created_time = row
    if isinstance(rid, bool) or not isinstance(rid, int):
        raise ValueError(f"archive {name}: a record has the id {rid!r}, not an integer")
    where = f"archive {name}: record {rid}"
    if status not in STATUSES:  # a file from elsewhere may have been written without our CHECK constraint
        raise ValueError(f"{where} has unknown status {status!r}")
    coords = loads_stored(x, f"{where}, field x")
    if (
        not isinstance(coords, list)
        or not coords
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in coords)
    ):
        raise ValueError(f"{where}, field x: expected a list of numbers, got {x[:80]!r}")
    try:
        point = [float(v) for v in coords]
    except OverflowError:
        raise ValueError(f"{where}, field x: a coordinate overflows float64") from None
    if not all(math.isfinite(v) for v in point):
        raise ValueError(f"{where}, field x: non-finite coordinate in {x[:80]!r}")
    if dim is not None and len(point) != dim:
        raise ValueError(f"{where}, field x: {len(point)} coordinates where the archive has {dim}")
    if isinstance(generation, bool) or not isinstance(generation, int):
        raise ValueError(f"{where}, field generation: expected an integer, got {generation!r}")
    if status == EVALUATED:
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
            raise ValueError(f"{where} is evaluated but its value is {value!r}, not a finite number")
        value = float(value)
    elif value is not None:
        raise ValueError(f"{where} is {status} but has the value {value!r}")
    if reason is not None and not isinstance(reason, str):
        raise ValueError(f"{where}, field reason: expected text, got {reason!r}")
    for label, t in (("ask_time", ask_time), ("tell_time", tell_time), ("created_time", created_time)):
        if t is not None and (not isinstance(t, (int, float)) or isinstance(t, bool) or not math.isfinite(t)):
            raise ValueError(f"{where}, field {label}: expected a finite time or NULL, got {t!r}")
    if not isinstance(source, str) or not source:
        raise ValueError(f"{where}, field source: expected a non-empty text, got {source!r}")
    return Record(
        id=rid, x=np.asarray(point, dtype=float), generation=generation, status=status, value=value, reason=reason,
        ask_time=None if ask_time is None else float(ask_time), tell_time=None if tell_time is None else float(tell_time),
        source=source, created_time=None if created_time is None else float(created_time),
    )  # fmt: skip
