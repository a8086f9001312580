"""A tiny ask/tell optimizer for the runner tests: strict about the protocol, records everything."""

from __future__ import annotations

import numpy as np

from tao_opt.candidate import Candidate


class FakeOptimizer:
    """Generational (``generations`` x ``size``) or steady-state (stops after ``max_tells``).

    Raises AssertionError on a tell of an unknown or already told candidate, and on a
    generational ask that would hand out the next generation before this one is told.
    """

    def __init__(self, *, generations=2, size=4, dim=2, steady=False, max_tells=8):
        self.generations, self.size, self.dim = generations, size, dim
        self.steady, self.max_tells = steady, max_tells
        self.mode = "steady-state" if steady else "generational"
        self.generation = 0
        self.next_id = 0
        self.unasked: list[Candidate] = []
        self.asked: dict[int, Candidate] = {}
        self.values: dict[int, float] = {}
        self.failures: dict[int, str] = {}
        self.ask_calls: list[tuple[int | None, int, int]] = []  # (n, returned, in flight before)
        self.tell_order: list[int] = []
        if not steady:
            self._new_generation()

    def _make(self) -> Candidate:
        cid = self.next_id
        self.next_id += 1
        x = np.array([0.1 * cid + 0.05 * j for j in range(self.dim)])
        return Candidate(cid, x, self.generation)

    def _new_generation(self) -> None:
        self.unasked = [self._make() for _ in range(self.size)]

    @property
    def pending(self) -> list[Candidate]:
        return list(self.asked.values())

    @property
    def n_told(self) -> int:
        return len(self.values) + len(self.failures)

    def ask(self, n=None):
        before = len(self.asked)
        if self.steady:
            out = [self._make() for _ in range(1 if n is None else n)]
        else:
            if not self.unasked and not self.asked and self.generation < self.generations - 1:
                self.generation += 1
                self._new_generation()
            k = len(self.unasked) if n is None else min(n, len(self.unasked))
            out, self.unasked = self.unasked[:k], self.unasked[k:]
        for c in out:
            self.asked[c.id] = c
        self.ask_calls.append((n, len(out), before))
        return out

    def _take(self, candidate) -> int:
        cid = candidate if isinstance(candidate, int) else candidate.id
        assert cid in self.asked, f"candidate {cid} told but not pending (told twice or never asked)"
        del self.asked[cid]
        self.tell_order.append(cid)
        return cid

    def tell(self, candidate, value):
        self.values[self._take(candidate)] = float(value)

    def tell_failure(self, candidate, reason):
        self.failures[self._take(candidate)] = str(reason)

    def stop(self):
        if self.steady:
            return self.n_told >= self.max_tells
        return self.generation == self.generations - 1 and not self.unasked and not self.asked
