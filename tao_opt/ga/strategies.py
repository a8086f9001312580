"""The GA's two ways of running a population: generational and steady-state.

A strategy decides how a generation's candidates are produced and handed out,
how a told result is folded into the population, when a generation is
complete, and which individuals survive it. The optimizer
(:class:`tao_opt.ga.optimizer.TAOptimizer`) keeps the run's state, the
variation operators and the archive; a strategy reads and changes them through
:class:`GAHost`.

* :class:`Generational`: one generation at a time; elitist (mu + lambda)
  survivor selection when every candidate of the generation is told; a failed
  candidate of the generation is replaced (:mod:`tao_opt.ga.replacement`).
* :class:`SteadyState`: candidates are always available; each told result
  joins the population (the ``population_size`` best so far, replace-worst);
  parents are picked by tournament; a generation is counted every
  ``population_size`` results.
"""

from __future__ import annotations

import contextlib
import enum
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Protocol, Sequence

import numpy as np
from deap import tools

from tao_opt.archive import Archive, Record
from tao_opt.candidate import Candidate
from tao_opt.diagnostics import GenerationDiagnostics
from tao_opt.ga import operators as ops
from tao_opt.pipeline import CONFIRM_SOURCE, REPLICATE_SOURCE
from tao_opt.space import SearchSpace

__all__ = ["GAMode", "GAState", "GAHost", "Strategy", "Generational", "SteadyState", "make_strategy", "GA_SOURCE"]

#: ``source`` of the archive records the GA creates.
GA_SOURCE = "ga"
#: Sources whose records the GA tells: its own candidates and the monitor's replicate requests.
GA_TOLD = (GA_SOURCE, REPLICATE_SOURCE)
#: Records that never join the GA's selection (re-evaluations of known points).
NOT_SELECTED = (REPLICATE_SOURCE, CONFIRM_SOURCE)


class GAMode(str, enum.Enum):
    """The ``mode`` setting of :class:`~tao_opt.ga.optimizer.TAOptimizer`."""

    GENERATIONAL = "generational"
    STEADY_STATE = "steady-state"


@dataclass
class GAState:
    """What the optimizer must persist to resume exactly (stored as JSON in the archive)."""

    generation: int = 0  # index of the current generation = number of completed generations
    created: bool = False  # candidates of the current generation exist in the archive
    population: list[int] | None = None  # record ids of the parents (generational mode)
    watermark: int = 0  # records with id >= watermark join the next selection
    replacements: int = 0  # failed candidates replaced in the current generation
    told_in_generation: int = 0  # steady-state: results told since the last generation mark
    monitor: Any = None  # the monitor's warm start for the next analysis, JSON
    # the monitor's verdict on the last row (Advice.to_dict()): the GA phase ends on it, so a run resumed
    # between that row's commit and the next phase's must not analyse again to get it
    advice: Any = None
    replicates: list[list[float]] | None = None  # steady-state: the last row's replicate points, not asked yet

    def to_json(self, rng: ops.OwnRandom) -> dict[str, Any]:
        return {**vars(self), "random": rng.to_json()}


class GAHost(Protocol):
    """What a strategy reads and changes of the optimizer that runs it."""

    archive: Archive
    space: SearchSpace
    maximize: bool
    population_size: int
    tournament_size: int
    selection: str
    _state: GAState
    _rng: ops.OwnRandom
    _queue: list[int]
    _open: set[int]
    _reasked: set[int]
    _population: list[ops.Individual]
    _children: dict[int, ops.Individual]
    _user_ops: dict[str, Callable[..., Any] | None]

    def _create_generation(self, hand_out: int | None = 0) -> int: ...

    def _hand_out(self, ids: list[int], mark: bool = True) -> list[Candidate]: ...

    def _offspring(
        self, parents: Sequence[ops.Individual], n: int, rand: Any
    ) -> tuple[list[ops.Individual], np.ndarray]: ...

    def _individuals(self, ids: Iterable[int]) -> list[ops.Individual]: ...

    def _replicates(self, generation: int, row: GenerationDiagnostics | None = None) -> np.ndarray: ...

    def _replace_failed(self) -> None: ...

    def _save_state(self) -> None: ...


class Strategy(Protocol):
    """How a population is run (see the module's description)."""

    mode: GAMode

    def ask(self, n: int | None) -> list[Candidate]:
        """Hand out up to ``n`` GA candidates (None: the strategy's default)."""

    def waiting(self) -> set[int]:
        """Ids of asked GA candidates out for evaluation beyond the current generation's open set."""

    def fold(self, record: Record, value: float | None) -> None:
        """Fold a told result (``value`` None: failed) of a GA or replicate ``record`` into the run."""

    def complete(self) -> bool:
        """Whether the current generation is complete."""

    def select(self) -> None:
        """Update the population and state at the end of a generation (before ``generation`` moves on)."""

    def replicates_after(self, row: GenerationDiagnostics) -> np.ndarray | None:
        """Replicates to queue right after a generation completes (None: the strategy asks them later)."""

    def idle(self) -> bool:
        """The GA is between generations, with no candidate of its own out."""

    def partial(self) -> bool:
        """The current generation has results but is not complete."""

    def restore(self, ga_records: Sequence[Record]) -> None:
        """Rebuild the in-memory population and queues from the archive and the loaded state."""


class Generational:
    """One generation at a time; survivors chosen when all its candidates are told."""

    mode = GAMode.GENERATIONAL

    def __init__(self, host: GAHost) -> None:
        self.host = host

    def ask(self, n: int | None) -> list[Candidate]:
        host = self.host
        # candidates created now are recorded as asked in the creating write, and are exactly what is taken
        marked = not host._state.created and host._create_generation(hand_out=n) > 0
        take = host._queue if n is None else host._queue[:n]
        host._queue = host._queue[len(take) :]
        return host._hand_out(take, mark=not marked)

    def waiting(self) -> set[int]:
        return set()

    def fold(self, record: Record, value: float | None) -> None:
        if record.source == REPLICATE_SOURCE:  # outside the population: no selection, no replacement
            return
        if value is None and record.generation == self.host._state.generation:
            self.host._replace_failed()

    def complete(self) -> bool:
        return self.host._state.created and not self.host._open

    def select(self) -> None:
        host = self.host
        pool = host._population + self._new_individuals()
        draws = host.selection == "tournament" or host._user_ops["select"] is not None  # "best" draws nothing
        with host._rng.active() if draws else contextlib.nullcontext():
            survivors = self._select(pool, host.population_size) if pool else []
        host._population = survivors
        host._state.population = [ind.record_id for ind in survivors if ind.record_id is not None]
        host._state.watermark = len(host.archive)
        host._state.created = False
        host._state.replacements = 0

    def replicates_after(self, row: GenerationDiagnostics) -> np.ndarray | None:
        return None

    def idle(self) -> bool:
        return not self.host._state.created

    def partial(self) -> bool:
        host = self.host
        return host._state.created and any(
            host.archive.record(i).status != "pending"
            for i in range(host._state.watermark, len(host.archive))
            if host.archive.record(i).source in GA_TOLD
        )

    def restore(self, ga_records: Sequence[Record]) -> None:
        host = self.host
        pending = [r.id for r in ga_records if r.status == "pending"]
        host._open = {i for i in pending if host.archive.record(i).generation == host._state.generation}
        host._population = host._individuals(host._state.population or [])
        # only the current generation's: an earlier one's pending records were dropped when the budget
        # completed it with what was told (``_ga_force_complete``), as the uninterrupted run drops them
        host._queue = sorted(host._open)

    def _select(self, pool: list[ops.Individual], k: int) -> list[ops.Individual]:
        host = self.host
        select = host._user_ops["select"]
        if select is not None:
            chosen = select(pool, k)
            # individuals of the pool (or clones of them): they carry the archive record they came from
            if chosen is None or isinstance(chosen, (str, bytes)) or not all(hasattr(i, "record_id") for i in chosen):
                raise ValueError(
                    "the select operator must return individuals of the pool it was given "
                    f"(select(individuals, k), as DEAP's selections do), got {type(chosen).__name__}"
                )
            return list(chosen)
        if host.selection == "tournament":
            return ops.select_tournament(pool, k, host.tournament_size)
        return ops.select_best(pool, k)

    def _new_individuals(self) -> list[ops.Individual]:
        """The records evaluated since the last selection (the generation's children, replacements,
        prior data told in between), in id order, as individuals: a child of this generation is
        its own individual, given its value (making it again from its record costs more)."""
        host = self.host
        children, host._children = host._children, {}
        fresh = []
        for i in range(host._state.watermark, len(host.archive)):
            record = host.archive.record(i)
            if record.status != "evaluated" or record.source in NOT_SELECTED or record.value is None:
                continue
            child = children.get(i)
            if child is None:
                child = ops.make_individual(record.x.tolist(), record.value, host.maximize, i)
            else:
                ops.assign_value(child, record.value)
                child.record_id = i
            fresh.append(child)
        return fresh


class SteadyState:
    """Candidates always available; each result joins the population (replace-worst)."""

    mode = GAMode.STEADY_STATE

    def __init__(self, host: GAHost) -> None:
        self.host = host

    def ask(self, n: int | None) -> list[Candidate]:
        host = self.host
        n = n if n is not None else 1
        if not host._state.created:
            host._create_generation()
        # candidates asked before a resume and never told go out again alone, before anything is bred:
        # in the interrupted run they were out, not waiting, so children bred now must see their results
        again = [i for i in host._queue if i in host._reasked][:n]
        if again:
            host._queue = [i for i in host._queue if i not in again]
            host._reasked.difference_update(again)
            return host._hand_out(again)
        take = host._queue[:n]
        host._queue = host._queue[len(take) :]
        if len(take) < n and host._state.replicates:
            take += self._replicate_records(n - len(take))
        missing = n - len(take)
        if missing:
            take += self._breed(missing)
        return host._hand_out(take)

    def waiting(self) -> set[int]:
        archive = self.host.archive
        return {
            r.id for src in GA_TOLD for r in archive.records(status="pending", source=src) if r.ask_time is not None
        }

    def fold(self, record: Record, value: float | None) -> None:
        host = self.host
        if record.source != REPLICATE_SOURCE:  # a replicate stays outside the population
            host._state.told_in_generation += 1
            if value is not None:
                self._join(record.id, value)
        host._save_state()

    def complete(self) -> bool:
        return self.host._state.told_in_generation >= self.host.population_size

    def select(self) -> None:
        self.host._state.told_in_generation -= self.host.population_size

    def replicates_after(self, row: GenerationDiagnostics) -> np.ndarray | None:
        return self.host._replicates(self.host._state.generation, row)

    def idle(self) -> bool:
        return not self.waiting()

    def partial(self) -> bool:
        return self.host._state.told_in_generation > 0

    def restore(self, ga_records: Sequence[Record]) -> None:
        host = self.host
        host._population = self._best_evaluated()
        host._queue = sorted(r.id for r in ga_records if r.status == "pending")
        host._reasked = {r.id for r in ga_records if r.status == "pending" and r.ask_time is not None}

    def _join(self, record_id: int, value: float) -> None:
        host = self.host
        record = host.archive.record(record_id)
        newcomer = ops.make_individual(record.x.tolist(), value, host.maximize, record_id)
        host._population = ops.select_best(host._population + [newcomer], host.population_size)

    def _replicate_records(self, n: int) -> list[int]:
        """Records for the first ``n`` replicate points the last row asked for. They become records
        only when handed out: a request the GA's stop overtakes leaves nothing pending."""
        host = self.host
        requested = host._state.replicates or []
        points, rest = requested[:n], requested[n:]
        with host.archive.transaction():
            ids = host.archive.add_candidates(points, host._state.generation, source=REPLICATE_SOURCE)
            host._state.replicates = rest or None
            host._save_state()
        return ids

    def _breed(self, n: int) -> list[int]:
        host = self.host
        with host._rng.active() as rand:
            if len(host._population) < 2:
                xs = ops.uniform_random(n, host.space.lower, host.space.upper, host._rng.numpy_generator())
            else:
                parents = tools.selTournament(host._population, max(2, n + n % 2), tournsize=host.tournament_size)
                _, xs = host._offspring(parents, n, rand)
        with host.archive.transaction():
            ids = host.archive.add_candidates(xs, host._state.generation, source=GA_SOURCE)
            host._save_state()
        return ids

    def _best_evaluated(self) -> list[ops.Individual]:
        """The population a resumed run rebuilds: the best of the GA's own evaluated records, as the live
        population holds only those (a stage's points and prior data never join it)."""
        archive = self.host.archive
        ids = [r.id for r in archive.records(status="evaluated", source=GA_SOURCE)]
        return ops.select_best(self.host._individuals(ids), self.host.population_size)


def make_strategy(mode: GAMode | str, host: GAHost) -> Strategy:
    """The strategy of ``mode`` (a :class:`GAMode` or its value) running ``host``.

    Raises:
        ValueError: an unknown mode (the message names it).
    """
    try:
        chosen = GAMode(mode)
    except ValueError:
        choices = ", ".join(repr(m.value) for m in GAMode)
        raise ValueError(f"mode must be one of {choices}; got {mode!r}") from None
    return Generational(host) if chosen is GAMode.GENERATIONAL else SteadyState(host)
