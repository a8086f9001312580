"""Candidates handed out by ``ask()`` and the best point, shared by the GA and the follow-up stages."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Candidate", "BestPoint"]


@dataclass(frozen=True, eq=False)
class Candidate:
    """A point to evaluate.

    Attributes:
        id: the archive record id; tell the result with this id (or the candidate).
        x: parameters in user units, shape ``(N,)`` (a read-only array).
        generation: the GA generation that produced it (-1 for prior data, and the
            stage's own step count for follow-up stages).
    """

    id: int
    x: np.ndarray
    generation: int

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Candidate):
            return NotImplemented
        return self.id == other.id and self.generation == other.generation and np.array_equal(self.x, other.x)

    def __hash__(self) -> int:
        return hash(self.id)

    def __repr__(self) -> str:
        coords = ", ".join(f"{v:.6g}" for v in self.x)
        return f"Candidate(id={self.id}, generation={self.generation}, x=[{coords}])"

    @classmethod
    def _trusted(cls, id: int, x: np.ndarray, generation: int) -> Candidate:
        """A candidate from archive fields, which are valid already (the frozen ``__init__`` costs several times more)."""
        candidate = object.__new__(cls)
        object.__setattr__(candidate, "__dict__", {"id": id, "x": x, "generation": generation})
        return candidate


@dataclass(frozen=True)
class BestPoint:
    """The best cleaned point of an archive.

    Attributes:
        x: parameters in user units.
        value: the mean of its evaluations (user's sign).
        n_evaluations: how many evaluations were merged into it.
        id: the id of one archive record at that point (the first).
    """

    x: np.ndarray
    value: float
    n_evaluations: int
    id: int
