"""What every follow-up stage shares: ask/tell bookkeeping in the run's archive.

A stage proposes *batches* of points (normalised coordinates); :meth:`Stage.ask`
turns them into archive records (``archive.add_candidates(..., source=...)``,
``mark_asked``) and :class:`~tao_opt.candidate.Candidate` objects; :meth:`Stage.tell`
writes each result with ``archive.set_value`` (``set_failed`` for a failure or a
non-finite value) and, when the whole batch is in, calls the stage's
``_batch_done`` to decide the next batch or to stop.
"""

from __future__ import annotations

import logging
from abc import ABC, abstractmethod
from typing import Any, Sequence

import numpy as np

from tao_opt.archive import Archive
from tao_opt.candidate import BestPoint, Candidate
from tao_opt.evaluation import unusable_value_reason
from tao_opt.runcore import batch_pairs, best_point_near, candidate_id, coerce_value, is_batch
from tao_opt.space import SearchSpace, as_space
from tao_opt.stopping.base import StopDecision, StopReason
from tao_opt.validation import check_flag, check_int
from tao_opt.validation import check_noise_level as check_level

__all__ = ["Stage", "Composite"]

logger = logging.getLogger("tao_opt.stages")


class Stage(ABC):
    """Base of the follow-up stages (ask/tell optimisers writing into a shared archive).

    Args:
        archive: the run's :class:`~tao_opt.archive.Archive` (read for data, written with results).
        space: the search space (its box is where candidates are clipped): a
            SearchSpace or ``[(lo, hi), ...]``; it must equal the archive's space when that is bound.
        maximize: the sense of the objective.
        source: the archive ``source`` of the records this stage creates (a non-empty string).
        max_evaluations: the stage's own budget of told results (successes and failures).

    An archive without a bound space gets ``space`` bound (:meth:`~tao_opt.archive.Archive.bind_space`): the
    stage's test for a point the archive holds and the archive's cleaning then measure in the same units. The
    binding comes before a stage checks its own arguments, so it stays when one of them is refused.

    Raises:
        ValueError: ``max_evaluations`` is not an integer >= 1, ``source`` is not a non-empty string, bad
            bounds, a space that differs from the archive's, or an unbound archive whose points have another
            number of coordinates.
        TypeError: ``archive`` is not an Archive.
    """

    name: str = "stage"

    def __init__(self, *, archive: Any, space: SearchSpace, maximize: bool, source: str, max_evaluations: int) -> None:
        check_int("max_evaluations", max_evaluations, minimum=1)
        if not isinstance(archive, Archive):
            raise TypeError(f"archive must be a tao_opt Archive, got {type(archive).__name__}")
        if not isinstance(source, str) or not source:
            raise ValueError(f"source must be a non-empty string, got {source!r}")
        space = as_space(space)
        if archive.space is not None and archive.space != space and not _contains(space, archive.space):
            raise ValueError(
                "space differs from the archive's space: a stage searches the box of its data "
                "(or a wider one with the same parameters, after an expansion of the bounds)"
            )
        if archive.space is None:
            archive.bind_space(space)
        self.archive = archive
        self.space = space
        self.maximize = check_flag("maximize", maximize)
        self.source = source
        self.max_evaluations = int(max_evaluations)
        self.n_evaluations = 0
        self.step = 0
        self._sign = 1.0 if self.maximize else -1.0
        self._queue: list[np.ndarray] = []  # proposed, not yet asked (normalised)
        self._outstanding: dict[int, np.ndarray] = {}  # asked, waiting for a result
        self._batch: list[tuple[int, np.ndarray, float | None]] = []  # told in the current batch
        self._batch_size = 0
        self._reasons: list[StopReason] = []

    # ------------------------------------------------------------------ for subclasses

    def _propose(self, points: Sequence[np.ndarray]) -> None:
        """Queue a new batch (normalised coordinates; clipped to the unit box)."""
        pts = [np.clip(np.asarray(p, dtype=float), 0.0, 1.0) for p in points]
        self._queue = pts
        self._batch = []
        self._batch_size = len(pts)
        self.step += 1

    def _finish(self, rule: str, message: str, figures: dict[str, Any]) -> None:
        """Stop the stage with a reason."""
        if not self._reasons:
            logger.info("%s stops: %s", self.name, message)
            self._reasons.append(StopReason(rule, message, figures))
        self._queue = []

    @abstractmethod
    def _batch_done(self, results: list[tuple[int, np.ndarray, float | None]]) -> None:
        """Called when every point of the batch was told: ``(id, u, signed value or None if failed)``."""

    def _data(self) -> tuple[np.ndarray, np.ndarray]:
        """Cleaned archive data: normalised points and signed values (larger is better)."""
        X, y = self.archive.points()
        if len(y) == 0:
            return np.zeros((0, self.space.dim)), np.zeros(0)
        return self.space.normalize(X), self._sign * np.asarray(y, dtype=float)

    # ------------------------------------------------------------------ ask / tell

    @property
    def stopped(self) -> bool:
        """True once the stage has said stop."""
        return bool(self._reasons)

    @property
    def pending(self) -> list[Candidate]:
        """Asked candidates waiting for a result."""
        return [self._candidate(i, u) for i, u in sorted(self._outstanding.items())]

    def owns(self, id: int) -> bool:
        """True when ``id`` is a candidate of this stage waiting for a result."""
        return int(id) in self._outstanding

    def _candidate(self, id: int, u: np.ndarray) -> Candidate:
        x = self.space.denormalize(u)
        x.setflags(write=False)
        return Candidate(int(id), x, self.step)

    def ask(self, n: int | None = None) -> list[Candidate]:
        """Hand out up to ``n`` candidates (all queued ones when None).

        Returns [] when the stage waits for results or has stopped.

        Raises:
            ValueError: ``n`` is not an integer >= 1 or None.
        """
        check_int("n", n, minimum=1, allow_none=True)
        self._check_budget()
        if self.stopped or not self._queue:
            return []
        room = self.max_evaluations - self.n_evaluations - len(self._outstanding)
        take = len(self._queue) if n is None else min(int(n), len(self._queue))
        take = max(0, min(take, room))
        if take == 0:
            return []
        pts, self._queue = self._queue[:take], self._queue[take:]
        X = self.space.clip(self.space.denormalize(np.array(pts)))
        with self.archive.transaction():
            ids = self.archive.add_candidates(X, generation=self.step, source=self.source)
            self.archive.mark_asked(ids)
        out = []
        for i, u in zip(ids, pts):
            self._outstanding[int(i)] = u
            out.append(self._candidate(int(i), u))
        return out

    def _resolve(self, c: Any) -> int:
        cid = candidate_id(c)
        if cid not in self._outstanding:
            try:
                record = self.archive.record(cid)
            except KeyError:
                raise KeyError(f"candidate {cid} is unknown to this stage's archive") from None
            told = f" (already told: {record.status})" if record.status != "pending" else ""
            raise ValueError(f"candidate {cid} is not a pending candidate of this {self.name} stage{told}")
        return cid

    def tell(self, candidate_or_id: Any, value: Any) -> None:
        """Record the result of one candidate, or of a batch: any iterable of candidates with as many values.

        A None, NaN or infinite value (or a magnitude above 1e150) marks the candidate failed. Values follow
        :func:`tao_opt.evaluation.as_objective_value`.

        Raises:
            KeyError: an id the archive does not hold.
            ValueError: a candidate of another optimizer, a candidate told twice,
                lengths that differ, an integer value too large for a float.
            TypeError: a value that is not a real number.
            In every case the archive is unchanged (a batch is checked whole first).
        """
        if is_batch(candidate_or_id):
            pairs = batch_pairs(candidate_or_id, value)
            ids = [self._resolve(c) for c, _ in pairs]
            checked = [self._check_value(i, v) for i, (_, v) in zip(ids, pairs)]
            with self.archive.transaction():  # one commit for the batch
                for i, v, (_, raw) in zip(ids, checked, pairs):
                    self._record(i, v, None if v is not None else unusable_value_reason(raw))
            return
        cid = self._resolve(candidate_or_id)
        v = self._check_value(cid, value)
        self._record(cid, v, None if v is not None else unusable_value_reason(value))

    def tell_failure(self, candidate_or_id: Any, reason: str) -> None:
        """Mark a candidate failed (it never enters the data).

        Raises:
            KeyError, ValueError: as :meth:`tell`.
            TypeError: ``reason`` is not a string.
        """
        if not isinstance(reason, str):
            raise TypeError(f"reason must be a string, got {type(reason).__name__} {reason!r}")
        cid = self._resolve(candidate_or_id)
        self._record(cid, None, reason or "failed")

    @staticmethod
    def _check_value(cid: int, value: Any) -> float | None:
        return coerce_value(value, cid)

    def _record(self, cid: int, value: float | None, reason: str | None) -> None:
        u = self._outstanding.pop(cid)
        if value is None:
            self.archive.set_failed(cid, reason or "failed")
        else:
            self.archive.set_value(cid, value)
        self.n_evaluations += 1
        self._batch.append((cid, u, None if value is None else self._sign * value))
        if len(self._batch) >= self._batch_size and not self._queue and not self._outstanding and not self.stopped:
            results, self._batch = self._batch, []
            self._batch_done(results)
        self._check_budget()

    def _check_budget(self) -> None:
        if not self.stopped and self.n_evaluations >= self.max_evaluations and not self._outstanding:
            self._finish(
                "max-evaluations",
                f"{self.name}: {self.n_evaluations} evaluations reached the stage's budget of {self.max_evaluations}",
                {"n_evaluations": self.n_evaluations, "max_evaluations": self.max_evaluations},
            )

    def __repr__(self) -> str:
        state = "stopped" if self.stopped else "running"
        return (
            f"{type(self).__name__}({state}, {self.n_evaluations}/{self.max_evaluations} evaluations, step {self.step})"
        )

    def stop(self) -> StopDecision:
        """Falsy while the stage should go on; else the reasons, with figures."""
        self._check_budget()
        return StopDecision(tuple(self._reasons))

    @property
    @abstractmethod
    def best(self) -> BestPoint | None:
        """The stage's current best point (user units, user's sign)."""

    def _best_point_at(self, u: np.ndarray) -> BestPoint | None:
        """The cleaned archive point nearest ``u`` (normalised) as a BestPoint (mean of its evaluations)."""
        return best_point_near(self.archive, self.space.denormalize(np.asarray(u, dtype=float)))


class Composite:
    """The ask/tell routing of a stage made of stages that share one archive (several ascents): a result goes to
    the part that asked its candidate. Subclasses give :meth:`_parts` and ``name``."""

    name: str = "stage"

    def _parts(self) -> Sequence[Stage]:
        raise NotImplementedError  # pragma: no cover

    @property
    def pending(self) -> list[Candidate]:
        """Asked candidates waiting for a result."""
        return [c for part in self._parts() for c in part.pending]

    def owns(self, id: int) -> bool:
        """True when ``id`` is a candidate of one of the parts waiting for a result."""
        return any(part.owns(int(id)) for part in self._parts())

    def _owner(self, c: Any) -> Stage:
        cid = candidate_id(c)
        parts = self._parts()
        for part in parts:
            if part.owns(cid):
                return part
        try:
            parts[0].archive.record(cid)
        except KeyError:
            raise KeyError(f"candidate {cid} is unknown to this stage's archive") from None
        raise ValueError(f"candidate {cid} is not a pending candidate of this {self.name} stage")

    def tell(self, candidate_or_id: Any, value: Any) -> None:
        """Record one result, or a batch (see :meth:`Stage.tell`); a batch is checked whole (owners, values)
        before anything is written."""
        if is_batch(candidate_or_id):
            pairs = batch_pairs(candidate_or_id, value)
            owners = [self._owner(c) for c, _ in pairs]
            values = [coerce_value(v, candidate_id(c)) for c, v in pairs]
            for part, (c, raw), v in zip(owners, pairs, values):
                part.tell(c, raw if v is None else v)  # a failed value keeps its own reason
            return
        self._owner(candidate_or_id).tell(candidate_or_id, value)

    def tell_failure(self, candidate_or_id: Any, reason: str) -> None:
        """Mark a candidate failed (see :meth:`Stage.tell_failure`)."""
        self._owner(candidate_or_id).tell_failure(candidate_or_id, reason)

    @property
    def best(self) -> BestPoint | None:
        """The best of the parts' current points (by the archive's mean value there), or None before any."""
        points = [b for part in self._parts() if (b := part.best) is not None]
        if not points:
            return None
        sign = 1.0 if getattr(self, "maximize", True) else -1.0
        return max(points, key=lambda b: sign * b.value)


def _contains(wide: SearchSpace, narrow: SearchSpace) -> bool:
    """Whether ``wide`` has the parameters of ``narrow`` and a box that contains its box."""
    return (
        wide.names == narrow.names
        and bool(np.all(wide.lower <= narrow.lower))
        and bool(np.all(wide.upper >= narrow.upper))
    )


def check_noise_level(noise_level: Any) -> float:
    """A stage's ``noise_level`` as a float (None: 0), by the library's one rule
    (:func:`tao_opt.validation.check_noise_level`).

    Raises:
        ValueError: a bool, a non-number, a negative, non-finite or above 1e150 value (the message names it).
    """
    level = check_level(noise_level)
    return 0.0 if level is None else level


def check_seed(seed: Any, *, generator: bool = True) -> Any:
    """``seed`` when it is None, an integer >= 0 or (with ``generator``) a ``numpy.random.Generator``.

    Raises:
        ValueError: anything else (the message names ``seed``).
    """
    if generator and isinstance(seed, np.random.Generator):
        return seed
    if seed is not None and (isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0):
        kinds = "None, an integer >= 0 or a numpy Generator" if generator else "None or an integer >= 0"
        raise ValueError(f"seed must be {kinds}, got {seed!r}")
    return seed


def stage_rng(seed: Any) -> np.random.Generator:
    """The stage's generator from ``seed`` (:func:`check_seed`).

    Raises:
        ValueError: a seed :func:`check_seed` refuses.
    """
    seed = check_seed(seed)
    return seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
