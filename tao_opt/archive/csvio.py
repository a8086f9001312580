"""CSV export and import of archives (stdlib ``csv``; comma-separated, UTF-8)."""

from __future__ import annotations

import csv
import logging
import math
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

from tao_opt.archive.record import EVALUATED, FAILED, STATUSES, Record, Status
from tao_opt.space import SearchSpace

if TYPE_CHECKING:  # pragma: no cover
    from tao_opt.archive.core import Archive

__all__ = ["MISSING_VALUE_REASON", "read_csv", "write_csv"]

logger = logging.getLogger("tao_opt.archive")

#: Failure reason of rows imported without a usable objective value.
MISSING_VALUE_REASON = "missing value in CSV"
#: Source of rows imported from a table that has no source column.
CSV_SOURCE = "csv"

_HEAD = ("id", "generation", "status", "source")
_TAIL = ("value", "reason", "ask_time", "tell_time", "created_time")
_BOOKKEEPING = frozenset(_HEAD + _TAIL) - {"value"}


def write_csv(archive: Archive, path: str | Path) -> None:
    """Write one row per record of ``archive`` to ``path``.

    Columns: ``id, generation, status, source, <parameter names...>, value,
    reason, ask_time, tell_time, created_time``. Parameter names are the
    space's, or ``x0, x1, ...`` without a space. Numbers are written with
    ``repr`` (exact float64 round trip); None is an empty cell. The file is
    written to a temporary file and renamed, so a crash never leaves half a table.
    ``created_time`` is a column beyond the list in the issue: without it a
    CSV round trip would lose a field of the records.

    Raises:
        ValueError: a parameter name equals a bookkeeping column name.
        FileNotFoundError: the folder of ``path`` does not exist.
    """
    path = Path(path)
    names = list(archive.space.names) if archive.space is not None else [f"x{i}" for i in range(archive.dim or 0)]
    clash = sorted(set(names) & set(_HEAD + _TAIL))
    if clash:
        raise ValueError(f"cannot write CSV: parameter names {clash} clash with the bookkeeping columns")
    if not path.parent.exists():
        raise FileNotFoundError(f"cannot write CSV {str(path)!r}: folder {str(path.parent)!r} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=path.name, suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            writer = csv.writer(f)
            writer.writerow([*_HEAD, *names, *_TAIL])
            for r in archive.records():
                writer.writerow([
                    r.id, r.generation, r.status, r.source, *(repr(float(v)) for v in r.x),
                    _cell(r.value), _cell(r.reason), _cell(r.ask_time), _cell(r.tell_time), _cell(r.created_time),
                ])  # fmt: skip
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
    logger.info("wrote %d records to %s", len(archive), path)


def _cell(value: float | str | None) -> str:
    if value is None:
        return ""
    return value if isinstance(value, str) else repr(float(value))


class _Table:
    """The parsed cells of a CSV file, with the positions needed for error messages."""

    def __init__(self, path: Path) -> None:
        self.path = path
        if not path.is_file():
            raise FileNotFoundError(f"CSV file {str(path)!r} not found")
        # utf-8-sig: tables saved by spreadsheet programs often start with a byte-order mark
        with open(path, encoding="utf-8-sig", newline="") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if header is None:
                raise ValueError(f"{str(path)!r}: the file is empty (no header line)")
            self.header = [name.strip() for name in header]
            self.rows: list[tuple[int, list[str]]] = []
            for row in reader:
                if not any(cell.strip() for cell in row):
                    continue
                if len(row) != len(self.header):
                    raise ValueError(
                        f"{self.where(reader.line_num)}: {len(row)} fields, the header has {len(self.header)}"
                    )
                self.rows.append((reader.line_num, row))  # raw: reasons keep their spaces
        repeated = sorted({n for n in self.header if self.header.count(n) > 1})
        if repeated:
            raise ValueError(f"{self.where(1)}: repeated column names {repeated}")
        self.index = {name: i for i, name in enumerate(self.header)}

    def where(self, line: int, column: str | None = None) -> str:
        text = f"{str(self.path)!r}, line {line}"
        return text if column is None else f"{text}, column {column!r}"

    def require(self, column: str, what: str) -> None:
        if column not in self.index:
            raise ValueError(f"{self.where(1, column)}: no such {what} column; the columns are {self.header}")

    def cell(self, row: list[str], column: str) -> str:
        i = self.index.get(column)
        return "" if i is None else row[i]

    def is_numeric(self, column: str) -> bool:
        cells = [row[self.index[column]] for _, row in self.rows]
        filled = [c for c in cells if c.strip()]
        return bool(filled) and all(_is_float(c) for c in filled)

    def number(self, line: int, row: list[str], column: str, *, finite: bool = True) -> float:
        text = self.cell(row, column)
        try:
            number = float(text)
        except ValueError:
            raise ValueError(f"{self.where(line, column)}: {text!r} is not a number") from None
        if finite and not math.isfinite(number):
            raise ValueError(f"{self.where(line, column)}: {text!r} is not a finite number")
        return number

    def optional_number(self, line: int, row: list[str], column: str) -> float | None:
        return None if not self.cell(row, column).strip() else self.number(line, row, column)

    def integer(self, line: int, row: list[str], column: str, default: int) -> int:
        text = self.cell(row, column)
        if not text.strip():
            return default
        try:
            return int(text)
        except ValueError:
            raise ValueError(f"{self.where(line, column)}: {text!r} is not an integer") from None


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_csv(
    cls: type[Archive],
    path: str | Path,
    *,
    objective: str = "value",
    params: Sequence[str] | None = None,
    space: SearchSpace | None = None,
    path_out: str | Path | None = None,
    status_column: str = "status",
    duplicate_tol: float,
) -> Archive:
    """Load a table written by :meth:`Archive.to_csv`, or any table of evaluations.

    A foreign table (a DOE, results of another tool) needs only parameter
    columns and an objective column. Decisions for such tables:

    * ``params`` defaults to ``space.names`` when a space is given, else to
      every column other than the objective and the bookkeeping columns
      (``id, generation, status, source, reason, ask_time, tell_time,
      created_time``) whose filled cells are all numbers; text columns
      (comments, case names) are skipped and logged.
    * Without a status column, a row whose objective is empty or NaN becomes
      a failed record with reason ``"missing value in CSV"`` (an infinite
      value: reason ``"non-finite value ... in CSV"``), all others are
      evaluated. With a status column the status is kept: an evaluated row
      must have a finite value, a pending or failed row must have none.
      ``status_column="status"`` (the default) may be absent; another name
      must exist.
    * Missing ``generation`` is -1, missing ``source`` is ``"csv"``, missing
      times are None. With an ``id`` column, rows are taken in id order and
      numbered 0, 1, ... (ids of a table written by ``to_csv`` stay as they are).
    * Parameter cells must be finite numbers; points outside the space's
      bounds are kept (as by ``add_candidates``).

    Args:
        path: the CSV file (comma-separated, UTF-8, header line first).
        objective: name of the objective column.
        params: names of the parameter columns, in the space's order.
        space: bound to the new archive; its dimension must match ``params``.
        path_out: None for an in-memory archive, or a SQLite file (new or empty)
            to hold the loaded records.
        status_column: name of the status column.
        duplicate_tol: passed to the new archive.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: an unknown column, a cell that is not a number, an unknown
            status, a row with the wrong number of fields, repeated ids, no
            parameter column, ``path_out`` already holding records. The
            message names the file, the line and the column.
    """
    table = _Table(Path(path))
    table.require(objective, "objective")
    has_status = status_column in table.index
    if not has_status and status_column != "status":
        table.require(status_column, "status")
    names = _param_columns(table, objective, status_column, params, space)
    records = [_parse_row(table, line, row, names, objective, status_column if has_status else None)
               for line, row in _ordered_rows(table)]  # fmt: skip
    records = [r.evolve(id=i) for i, r in enumerate(records)]
    archive = cls(path_out, space=space, duplicate_tol=duplicate_tol)
    try:
        if len(archive):
            raise ValueError(f"path_out {str(path_out)!r} already holds {len(archive)} records; give a new file")
        archive._insert_records(records)
    except Exception:
        archive.close()
        raise
    logger.info("loaded %d records (%d evaluated) from %s", len(archive), archive.n_evaluated, table.path)
    return archive


def _param_columns(
    table: _Table, objective: str, status_column: str, params: Sequence[str] | None, space: SearchSpace | None
) -> list[str]:
    if params is None and space is not None:
        params = list(space.names)
    if params is not None:
        names = [str(p) for p in params]
        for name in names:
            table.require(name, "parameter")
    else:
        reserved = _BOOKKEEPING | {objective, status_column}
        candidates = [c for c in table.header if c not in reserved]
        names = [c for c in candidates if table.is_numeric(c)]
        skipped = [c for c in candidates if c not in names]
        if skipped:
            logger.info("%s: columns %s are not numeric; not taken as parameters", table.path, skipped)
    if not names:
        raise ValueError(f"{table.where(1)}: no parameter column found; the columns are {table.header}")
    if space is not None and len(names) != space.dim:
        raise ValueError(
            f"{table.where(1)}: {len(names)} parameter columns {names} for a space of {space.dim} parameters"
        )
    return names


def _ordered_rows(table: _Table) -> list[tuple[int, list[str]]]:
    if "id" not in table.index:
        return table.rows
    ids = [table.integer(line, row, "id", default=-1) for line, row in table.rows]
    seen: dict[int, int] = {}
    for (line, row), rid in zip(table.rows, ids):
        if rid in seen:
            raise ValueError(f"{table.where(line, 'id')}: id {rid} repeats line {seen[rid]}")
        seen[rid] = line
    order = sorted(range(len(ids)), key=ids.__getitem__)
    if [ids[i] for i in order] != list(range(len(ids))):
        logger.info("%s: ids are not 0..%d; records are renumbered in id order", table.path, len(ids) - 1)
    return [table.rows[i] for i in order]


def _parse_row(
    table: _Table, line: int, row: list[str], names: list[str], objective: str, status_column: str | None
) -> Record:
    x = np.array([table.number(line, row, name) for name in names])
    text = table.cell(row, objective).strip()
    value = table.number(line, row, objective, finite=False) if text else math.nan
    reason = table.cell(row, "reason")
    if status_column is None:
        status: Status = EVALUATED if math.isfinite(value) else FAILED
        if status == FAILED and not reason:
            reason = MISSING_VALUE_REASON if math.isnan(value) else f"non-finite value {text!r} in CSV"
    else:
        text_status = table.cell(row, status_column).strip()
        if text_status not in STATUSES:
            raise ValueError(f"{table.where(line, status_column)}: status {text_status!r} is not one of {STATUSES}")
        status = cast(Status, text_status)
        if status == EVALUATED and not math.isfinite(value):
            raise ValueError(f"{table.where(line, objective)}: an evaluated row needs a finite value, got {text!r}")
        if status != EVALUATED and text:
            raise ValueError(f"{table.where(line, objective)}: a {status} row must not have a value, got {text!r}")
    return Record(
        id=0, x=x, generation=table.integer(line, row, "generation", default=-1), status=status,
        value=value if status == EVALUATED else None, reason=reason if status == FAILED else None,
        ask_time=table.optional_number(line, row, "ask_time"), tell_time=table.optional_number(line, row, "tell_time"),
        source=table.cell(row, "source") or CSV_SOURCE, created_time=table.optional_number(line, row, "created_time"),
    )  # fmt: skip
