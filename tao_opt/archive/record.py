"""One row of the archive: a candidate and what became of it."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

__all__ = ["EVALUATED", "FAILED", "PENDING", "STATUSES", "Record", "Status"]

Status = Literal["pending", "evaluated", "failed"]
PENDING: Status = "pending"
EVALUATED: Status = "evaluated"
FAILED: Status = "failed"
STATUSES: tuple[Status, ...] = (PENDING, EVALUATED, FAILED)


@dataclass(frozen=True, eq=False)
class Record:
    """An archived candidate. Immutable: the archive replaces a record when it changes.

    Attributes:
        id: sequential integer from 0, in order of creation.
        x: parameters, user units, shape ``(N,)``, read-only.
        generation: GA generation that produced it (``-1`` for prior data).
        status: ``"pending"`` (created, not told yet), ``"evaluated"`` or ``"failed"``.
        value: the objective value (finite float) when evaluated, else None.
        reason: why it failed (text) when failed, else None.
        ask_time: when it was handed out for evaluation, seconds since the epoch
            (``time.time()``), or None when it never was (prior data).
        tell_time: when its value or failure was recorded, seconds since the epoch, or None.
        source: who produced it (``"ga"``, ``"prior"``, ``"gradient-ascent"``, ``"csv"``...).
        created_time: when the record was created, seconds since the epoch, or None
            (unknown, e.g. imported from a foreign table).

    Two records are equal when all fields are equal (``x`` exactly, element by element).
    """

    id: int
    x: np.ndarray
    generation: int
    status: Status
    value: float | None = None
    reason: str | None = None
    ask_time: float | None = None
    tell_time: float | None = None
    source: str = "ga"
    created_time: float | None = field(default=None)

    def __post_init__(self) -> None:
        x = np.array(self.x, dtype=float)
        x.setflags(write=False)
        object.__setattr__(self, "x", x)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Record):
            return NotImplemented
        return (
            self.id == other.id
            and np.array_equal(self.x, other.x)
            and (self.generation, self.status, self.value, self.reason)
            == (other.generation, other.status, other.value, other.reason)
            and (self.ask_time, self.tell_time, self.source, self.created_time)
            == (other.ask_time, other.tell_time, other.source, other.created_time)
        )

    __hash__ = None  # type: ignore[assignment]  # mutable-looking array field: not hashable

    def evolve(self, **changes: Any) -> Record:
        """A copy with ``changes`` applied (like dataclasses.replace).

        The read-only ``x`` is shared, not copied: this runs at every ask and
        tell, and dataclasses.replace (which re-runs ``__init__``) costs several
        times more.
        """
        if "x" in changes or not changes.keys() <= _FIELDS:
            return replace(self, **changes)
        twin = object.__new__(Record)
        fields = twin.__dict__  # filled in place: a frozen dataclass only guards attribute assignment
        fields.update(self.__dict__)
        fields.update(changes)
        return twin

    @classmethod
    def batch(cls, first_id: int, X: np.ndarray, **fields: Any) -> list[Record]:
        """Records ``first_id, first_id + 1, ...`` at the rows of ``X``, sharing the other ``fields``.

        ``fields`` may hold ``ask_time`` as a list (one per row). The rows are
        read-only views of one read-only copy of ``X`` (no frozen-dataclass
        ``__init__`` and copy per row).
        """
        X = np.array(X, dtype=float)
        X.setflags(write=False)
        ask_times = fields.pop("ask_time", None)
        common = {f: _DEFAULTS[f] for f in _FIELDS} | fields
        records = []
        for i, x in enumerate(X):
            record = object.__new__(cls)
            object.__setattr__(
                record,
                "__dict__",
                {**common, "id": first_id + i, "x": x, "ask_time": ask_times[i] if ask_times is not None else None},
            )
            records.append(record)
        return records


_FIELDS = frozenset(Record.__dataclass_fields__)
_DEFAULTS = {name: f.default for name, f in Record.__dataclass_fields__.items()}
