"""CSV export and import of archive records (stdlib ``csv``; comma-separated, UTF-8).

This module knows rows and cells, not archives: :func:`parse_csv` turns a
table into :class:`~tao_opt.archive.record.Record` objects that
:meth:`Archive.add_records <tao_opt.archive.Archive.add_records>` inserts, and
:func:`write_csv` writes records to a table.
"""

from __future__ import annotations

import csv
import io
import logging
import math
import os
import re
import secrets
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from tao_opt.archive.record import EVALUATED, FAILED, STATUSES, Record, Status
from tao_opt.evaluation import MAX_OBJECTIVE_MAGNITUDE
from tao_opt.space import SearchSpace
from tao_opt.validation import check_output_file, is_plain_number

__all__ = ["MISSING_VALUE_REASON", "parameter_columns", "parse_csv", "write_csv"]

logger = logging.getLogger("tao_opt.archive")

#: Failure reason of rows imported without a usable objective value.
MISSING_VALUE_REASON = "missing value in CSV"
#: Source of rows imported from a table that has no source column.
CSV_SOURCE = "csv"

_HEAD = ("id", "generation", "status", "source")
_TAIL = ("value", "reason", "ask_time", "tell_time", "created_time")
_BOOKKEEPING = frozenset(_HEAD + _TAIL) - {"value"}
#: A number cell: ASCII digits, optional sign, fraction and exponent (no ``1_0``, no other scripts' digits).
_INTEGER = re.compile(r"[+-]?[0-9]+")
_BLANK = " \t"
#: Longest reason or source written to a cell (the csv module reads fields of at most 131,072 characters);
#: a longer one is cut and ends with :data:`TRUNCATION_MARKER`.
MAX_CSV_TEXT = 100_000
#: Ends a reason or source cut to :data:`MAX_CSV_TEXT` characters (``{n}``: the characters left out).
TRUNCATION_MARKER = " [... {n} characters cut in the CSV export]"
#: Longest integer cell (id, generation) read: the 19 digits of an int64, as the archive stores them.
_MAX_DIGITS = 19


def write_csv(path: str | Path, records: Sequence[Record], names: Sequence[str]) -> None:
    """Write one row per record to ``path``.

    Columns: ``id, generation, status, source, <names...>, value, reason,
    ask_time, tell_time, created_time``. Numbers are written with ``repr``
    (exact float64 round trip); None is an empty cell. The table goes to a
    temporary file in the same folder (created with the user's umask) that is
    then renamed, so a crash never leaves half a table.

    What :func:`parse_csv` could not read back is cleaned in reasons and
    sources: a NUL character becomes U+FFFD, and a text longer than
    :data:`MAX_CSV_TEXT` (100,000) characters is cut to that length, ending
    with :data:`TRUNCATION_MARKER`.

    Raises:
        ValueError: a parameter name equals a bookkeeping column name, or another parameter name,
            once outer spaces are stripped (as :func:`parse_csv` reads the header), or holds a NUL
            character, or is longer than :data:`MAX_CSV_TEXT` characters; ``path`` is a
            folder, names no file, or is not a regular file (a symbolic link is written through).
        FileNotFoundError: the folder of ``path`` does not exist.
    """
    path = check_output_file(path, "path")
    names = [str(n) for n in names]
    _check_names(names)
    if not path.parent.exists():
        raise FileNotFoundError(f"cannot write CSV {str(path)!r}: folder {str(path.parent)!r} does not exist")
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # mode 0o666 & ~umask, as open() gives
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            writer = csv.writer(f)
            writer.writerow([*_HEAD, *names, *_TAIL])
            for r in records:
                writer.writerow([
                    r.id, r.generation, r.status, _text(r.source), *(repr(float(v)) for v in r.x),
                    _cell(r.value), _text(r.reason), _cell(r.ask_time), _cell(r.tell_time), _cell(r.created_time),
                ])  # fmt: skip
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    logger.info("wrote %d records to %s", len(records), path)


def _check_names(names: list[str]) -> None:
    """Refuse parameter names that :func:`parse_csv` would not read back as written."""
    clash = sorted({n for n in names if n.strip() in _HEAD + _TAIL})
    if clash:
        raise ValueError(
            f"cannot write CSV: parameter names {clash} clash with the bookkeeping columns "
            f"{list(_HEAD + _TAIL)} (outer spaces are stripped when the table is read)"
        )
    stripped = Counter(n.strip() for n in names)
    repeated = [n for n in names if stripped[n.strip()] > 1]
    if repeated:
        raise ValueError(
            f"cannot write CSV: parameter names {repeated} become the same column once outer spaces are "
            "stripped (as the table is read)"
        )
    bad = [n if len(n) <= 40 else n[:40] + "..." for n in names if "\x00" in n or len(n) > MAX_CSV_TEXT]
    if bad:
        raise ValueError(
            f"cannot write CSV: parameter names {bad} hold a NUL character or are longer than {MAX_CSV_TEXT} characters"
        )


def _text(text: str | None) -> str:
    """A reason or source as a cell :func:`parse_csv` reads: NUL as U+FFFD, at most MAX_CSV_TEXT characters."""
    if text is None:
        return ""
    text = text.replace("\x00", "\ufffd")
    if len(text) > MAX_CSV_TEXT:
        keep = MAX_CSV_TEXT - len(TRUNCATION_MARKER.format(n=len(text)))  # n has at most these digits
        text = text[:keep] + TRUNCATION_MARKER.format(n=len(text) - keep)
    return text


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
        data = path.read_bytes()
        nul = data.find(b"\x00")
        if nul >= 0:
            line = data.count(b"\n", 0, nul) + 1
            raise ValueError(f"{self.where(line)}: a NUL byte (a binary or damaged file?)")
        try:  # utf-8-sig: tables saved by spreadsheet programs often start with a byte-order mark
            text = data.decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            line = data.count(b"\n", 0, exc.start) + 1
            raise ValueError(
                f"{self.where(line)}: byte 0x{data[exc.start]:02x} is not UTF-8 (save the table as "
                "UTF-8; latin-1 and other encodings are not guessed)"
            ) from None
        reader = csv.reader(io.StringIO(text, newline=""))
        try:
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
        except csv.Error as exc:
            raise ValueError(f"{self.where(reader.line_num)}: not a readable CSV row ({exc})") from None
        repeated = sorted(name for name, count in Counter(self.header).items() if count > 1)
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

    def kind(self, column: str) -> str:
        """``"numeric"`` (every filled cell a number), ``"text"`` (none is) or ``"empty"``; mixed is refused."""
        i = self.index[column]
        filled = [(line, row[i]) for line, row in self.rows if row[i].strip(_BLANK)]
        if not filled:
            return "empty"
        numeric = [_is_number(c) for _, c in filled]
        if all(numeric):
            return "numeric"
        if not any(numeric):
            return "text"
        line, cell = filled[numeric.index(False)]
        raise ValueError(
            f"{self.where(line, column)}: {cell[:40]!r} is not a number, though the column holds "
            "numbers elsewhere (fix the cell, or name the parameter columns with params=)"
        )

    def number(self, line: int, row: list[str], column: str, *, finite: bool = True) -> float:
        text = self.cell(row, column)
        if not _is_number(text):
            raise ValueError(f"{self.where(line, column)}: {text[:40]!r} is not a number")
        number = float(text)
        if finite and not math.isfinite(number):
            raise ValueError(f"{self.where(line, column)}: {text!r} is not a finite number")
        return number

    def optional_number(self, line: int, row: list[str], column: str) -> float | None:
        return None if not self.cell(row, column).strip(_BLANK) else self.number(line, row, column)

    def integer(self, line: int, row: list[str], column: str, default: int) -> int:
        text = self.cell(row, column).strip(_BLANK)
        if not text:
            return default
        if not _INTEGER.fullmatch(text) or len(text.lstrip("+-")) > _MAX_DIGITS:
            raise ValueError(
                f"{self.where(line, column)}: {text[:40]!r} is not an integer (at most {_MAX_DIGITS} digits)"
            )
        number = int(text)
        if not np.iinfo(np.int64).min <= number <= np.iinfo(np.int64).max:
            raise ValueError(f"{self.where(line, column)}: {text!r} is beyond the 64-bit integers")
        return number


def _is_number(text: str) -> bool:
    return is_plain_number(text.strip(_BLANK))


def parse_csv(
    path: str | Path,
    *,
    objective: str = "value",
    params: Sequence[str] | None = None,
    space: SearchSpace | None = None,
    status_column: str = "status",
) -> list[Record]:
    """The records of a table written by :meth:`Archive.to_csv`, or of any table of evaluations.

    A foreign table (a DOE, results of another tool) needs only parameter
    columns and an objective column. Decisions for such tables:

    * ``params`` defaults to ``space.names`` when a space is given, else to
      every column other than the objective and the bookkeeping columns
      (``id, generation, status, source, reason, ask_time, tell_time,
      created_time``) whose filled cells are all numbers. A column of text
      only (comments, case names) or of empty cells is skipped with a
      warning; a column of numbers with one non-number cell is refused.
    * A number is ASCII digits with an optional sign, fraction and exponent
      (or inf / nan): ``1_0``, ``0x1A`` and other scripts' digits are not numbers.
    * Without a status column, a row whose objective is empty or NaN becomes
      a failed record with reason ``"missing value in CSV"`` (an infinite
      value: reason ``"non-finite value ... in CSV"``; a value beyond
      ``+-1e150``, as :meth:`~tao_opt.TAOptimizer.tell` takes it: reason
      ``"value ... beyond +-1e+150 in CSV"``), all others are
      evaluated. With a status column the status is kept: an evaluated row
      must have a finite value (one beyond ``+-1e150`` becomes a failed record, as
      above), a pending or failed row must have none.
      ``status_column="status"`` (the default) may be absent; another name
      must exist.
    * Missing ``generation`` is -1, missing ``source`` is ``"csv"``, missing
      times are None. With an ``id`` column, rows are taken in id order and
      numbered 0, 1, ... (ids of a table written by ``to_csv`` stay as they are).
    * Parameter cells must be finite numbers; points outside the space's
      bounds are kept (as by ``add_candidates``).
    * The file must be UTF-8 (a byte-order mark is allowed) without NUL
      bytes, with fields of at most 131,072 characters (the csv module's limit).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: an unknown column, the objective among ``params``, a cell
            that is not a number, an unknown status, a row with the wrong
            number of fields, repeated ids, no parameter column, bytes that
            are not UTF-8, a NUL byte, an over-long field. The message names
            the file, the line and the column.
    """
    table = _Table(Path(path))
    table.require(objective, "objective")
    has_status = status_column in table.index
    if not has_status and status_column != "status":
        table.require(status_column, "status")
    names = _param_columns(table, objective, status_column, params, space)
    records = [_parse_row(table, line, row, names, objective, status_column if has_status else None)
               for line, row in _ordered_rows(table)]  # fmt: skip
    return [r.evolve(id=i) for i, r in enumerate(records)]


def parameter_columns(
    path: str | Path,
    *,
    objective: str = "value",
    params: Sequence[str] | None = None,
    space: SearchSpace | None = None,
    status_column: str = "status",
) -> list[str]:
    """The parameter columns :func:`parse_csv` would take from this table (same rules, same errors)."""
    table = _Table(Path(path))
    table.require(objective, "objective")
    return _param_columns(table, objective, status_column, params, space)


def _param_columns(
    table: _Table, objective: str, status_column: str, params: Sequence[str] | None, space: SearchSpace | None
) -> list[str]:
    if params is None and space is not None:
        params = list(space.names)
    if params is not None:
        if isinstance(params, (str, bytes)):
            raise ValueError(f"params must be a sequence of column names, got the string {params!r}")
        names = [str(p).strip() for p in params]  # as the header's names (a space's ' chord' is column 'chord')
        for name in names:
            table.require(name, "parameter")
        if objective in names:
            raise ValueError(f"{table.where(1, objective)}: the objective column is also listed in params {names}")
        if status_column in names:
            raise ValueError(f"{table.where(1, status_column)}: the status column is also listed in params {names}")
        repeated = sorted(name for name, count in Counter(names).items() if count > 1)
        if repeated:
            raise ValueError(f"params names columns {repeated} more than once")
    else:
        reserved = _BOOKKEEPING | {objective, status_column}
        candidates = [c for c in table.header if c not in reserved]
        kinds = {c: table.kind(c) for c in candidates}
        names = [c for c in candidates if kinds[c] == "numeric"]
        numeric = set(names)
        skipped = [c for c in candidates if c not in numeric]
        if skipped:
            logger.warning(
                "%s: columns %s hold no number (text or empty); not taken as parameters", table.path, skipped
            )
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
    for (line, _row), rid in zip(table.rows, ids):
        if rid in seen:
            raise ValueError(f"{table.where(line, 'id')}: id {rid} repeats line {seen[rid]}")
        seen[rid] = line
    order = sorted(range(len(ids)), key=ids.__getitem__)
    if [ids[i] for i in order] != list(range(len(ids))):
        logger.info("%s: ids are not 0..%d; records are renumbered in id order", table.path, len(ids) - 1)
    return [table.rows[i] for i in order]


def _beyond_bound(text: str) -> str:
    """The failure reason of a CSV value beyond +-MAX_OBJECTIVE_MAGNITUDE (as tell() takes it)."""
    return f"value {text!r} beyond +-{MAX_OBJECTIVE_MAGNITUDE:g} in CSV"


def _parse_row(
    table: _Table, line: int, row: list[str], names: list[str], objective: str, status_column: str | None
) -> Record:
    x = np.array([table.number(line, row, name) for name in names])
    text = table.cell(row, objective).strip(_BLANK)
    value = table.number(line, row, objective, finite=False) if text else math.nan
    reason = table.cell(row, "reason")
    usable = abs(value) <= MAX_OBJECTIVE_MAGNITUDE  # as tell(): beyond it, squares overflow; NaN is not
    if status_column is None:
        status: Status = EVALUATED if usable else FAILED
        if status == FAILED and not reason:
            if math.isnan(value):
                reason = MISSING_VALUE_REASON
            elif math.isinf(value):
                reason = f"non-finite value {text!r} in CSV"
            else:
                reason = _beyond_bound(text)
    else:
        text_status = table.cell(row, status_column).strip()
        if text_status not in STATUSES:
            raise ValueError(f"{table.where(line, status_column)}: status {text_status!r} is not one of {STATUSES}")
        status = text_status
        if status == EVALUATED and not math.isfinite(value):
            raise ValueError(f"{table.where(line, objective)}: an evaluated row needs a finite value, got {text!r}")
        if status == EVALUATED and not usable:  # an export of an archive that holds it: read back as tell takes it
            status, reason, text = FAILED, _beyond_bound(text), ""
        if status != EVALUATED and text:
            raise ValueError(f"{table.where(line, objective)}: a {status} row must not have a value, got {text!r}")
    return Record(
        id=0, x=x, generation=table.integer(line, row, "generation", default=-1), status=status,
        value=value if status == EVALUATED else None, reason=reason if status == FAILED else None,
        ask_time=table.optional_number(line, row, "ask_time"), tell_time=table.optional_number(line, row, "tell_time"),
        source=table.cell(row, "source") or CSV_SOURCE, created_time=table.optional_number(line, row, "created_time"),
    )  # fmt: skip
