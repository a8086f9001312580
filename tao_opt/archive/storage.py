"""Where an archive keeps its rows: in memory only, or in a SQLite file.

The :class:`~tao_opt.archive.Archive` holds the working state in memory and
writes every change through a :class:`Storage`; this module is the only place
that knows SQL. Nothing is pickled: parameters, metadata and history rows are
JSON text, so that opening an archive file from someone else cannot run code.
"""

from __future__ import annotations

import json
import logging
import sqlite3
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from tao_opt.archive.record import STATUSES, Record

__all__ = ["FORMAT_NAME", "SCHEMA_VERSION", "MemoryStorage", "SQLiteStorage", "Storage", "StoredState"]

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

    def close(self) -> None:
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
    """A SQLite file in WAL mode.

    With ``durable=False`` (``synchronous=NORMAL``) a crash or SIGKILL of the
    process loses nothing committed; a power loss or OS crash may lose the last
    few transactions (the database stays consistent). ``durable=True``
    (``synchronous=FULL``) makes each commit survive power loss too, at the
    price of an fsync per commit.

    Raises:
        ValueError: the file is not a tao-opt archive, or has a schema version
            this code does not know.
        FileNotFoundError: the folder of ``path`` does not exist.
    """

    def __init__(self, path: str | Path, *, durable: bool = False) -> None:
        self.path = Path(path)
        if not self.path.parent.exists():
            raise FileNotFoundError(f"archive path {str(self.path)!r}: folder {str(self.path.parent)!r} does not exist")
        # isolation_level=None: no implicit transactions; the archive issues BEGIN/COMMIT itself
        self._con = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
        try:
            self._check_or_create()
            self._con.execute("PRAGMA journal_mode=WAL")
            self._con.execute(f"PRAGMA synchronous={'FULL' if durable else 'NORMAL'}")
        except Exception:
            self._con.close()
            raise

    def _check_or_create(self) -> None:
        try:
            tables = {row[0] for row in self._con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        except sqlite3.DatabaseError as exc:
            raise ValueError(f"{str(self.path)!r} is not a tao-opt archive (not a SQLite database: {exc})") from None
        if not tables:
            self._create()
            return
        if "tao_opt_info" not in tables:
            raise ValueError(
                f"{str(self.path)!r} is a SQLite database but not a tao-opt archive "
                f"(it has tables {sorted(tables)} and no tao_opt_info table)"
            )
        info = dict(self._con.execute("SELECT key, value FROM tao_opt_info"))
        if info.get("format") != FORMAT_NAME:
            raise ValueError(f"{str(self.path)!r} is not a tao-opt archive (format marker {info.get('format')!r})")
        version = info.get("schema_version")
        if version != str(SCHEMA_VERSION):
            raise ValueError(
                f"archive {str(self.path)!r} has schema version {version!r}; this tao-opt reads version "
                f"{SCHEMA_VERSION} only (a newer tao-opt wrote it?)"
            )

    def _create(self) -> None:
        self._con.execute("BEGIN IMMEDIATE")
        try:
            # not executescript(): it would commit the open transaction first
            for statement in filter(str.strip, _SCHEMA.split(";")):
                self._con.execute(statement)
            self._con.executemany(
                "INSERT INTO tao_opt_info (key, value) VALUES (?, ?)",
                [("format", FORMAT_NAME), ("schema_version", str(SCHEMA_VERSION))],
            )
            self._con.execute("COMMIT")
        except Exception:
            self._con.execute("ROLLBACK")
            raise
        logger.info("created archive file %s (schema version %d)", self.path, SCHEMA_VERSION)

    def load(self) -> StoredState:
        records = [
            _row_to_record(row) for row in self._con.execute(f"SELECT {_RECORD_COLUMNS} FROM records ORDER BY id")
        ]
        meta = dict(self._con.execute("SELECT key, value FROM meta"))
        history = [row[0] for row in self._con.execute("SELECT row FROM history ORDER BY seq")]
        space = self._con.execute("SELECT value FROM tao_opt_info WHERE key='space'").fetchone()
        return StoredState(records, meta, history, None if space is None else space[0])

    def begin(self, level: int) -> None:
        self._con.execute("BEGIN IMMEDIATE" if level == 0 else f"SAVEPOINT level{level}")

    def commit(self, level: int) -> None:
        self._con.execute("COMMIT" if level == 0 else f"RELEASE level{level}")

    def rollback(self, level: int) -> None:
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
        self._con.close()


def _record_to_row(r: Record) -> tuple:
    # json writes float repr, which round-trips float64 exactly; SQLite REAL is float64 too
    return (
        r.id, json.dumps(r.x.tolist()), r.generation, r.status, r.value, r.reason,
        r.ask_time, r.tell_time, r.source, r.created_time,
    )  # fmt: skip


def _row_to_record(row: tuple) -> Record:
    rid, x, generation, status, value, reason, ask_time, tell_time, source, created_time = row
    if status not in STATUSES:  # a file from elsewhere may have been written without our CHECK constraint
        raise ValueError(f"record {rid} has unknown status {status!r}")
    return Record(
        id=int(rid), x=json.loads(x), generation=int(generation), status=status, value=value,
        reason=reason, ask_time=ask_time, tell_time=tell_time, source=source, created_time=created_time,
    )  # fmt: skip
