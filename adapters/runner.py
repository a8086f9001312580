"""Drive any ask/tell optimizer with an executor until it says stop.

The optimizer needs ``ask(n=None) -> list[Candidate]``, ``tell(candidate, value)``,
``tell_failure(candidate, reason)``, ``stop() -> StopDecision`` (truthy: stop) and
``pending``: :class:`tao_opt.TAOptimizer` and the follow-up stages have them.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from tao_opt.evaluation import EvalResult, check_picklable

from .evaluators import Evaluator, as_evaluator
from .executors import ExecutorHandle, evaluate_task

__all__ = ["run", "RunStats", "RunEvent"]

logger = logging.getLogger("tao_opt.adapters")

#: Seconds between two looks for futures cancelled behind the run's back (``Future.cancel()`` from
#: another thread, ``shutdown(cancel_futures=True)``): ``concurrent.futures.wait`` never wakes for them.
_CANCEL_POLL = 0.5


@dataclass(frozen=True)
class RunEvent:
    """What the ``progress`` callback receives after each told result.

    Attributes:
        candidate: the candidate just told.
        result: its evaluation result.
        n_told: results told so far in this run (values and failures).
        n_failed: failures told so far in this run.
        n_in_flight: candidates still being evaluated.
    """

    candidate: Any
    result: EvalResult
    n_told: int
    n_failed: int
    n_in_flight: int


@dataclass
class RunStats:
    """The outcome of :func:`run`.

    Attributes:
        n_told: results told to the optimizer (values and failures).
        n_failed: failures among them.
        n_resubmitted: evaluations submitted again after their worker was lost.
        decision: the optimizer's last ``stop()`` decision (truthy).
        wall_time: duration of the run, seconds.
        told_ids: candidate ids in the order their results were told.
    """

    n_told: int = 0
    n_failed: int = 0
    n_resubmitted: int = 0
    decision: Any = None
    wall_time: float = 0.0
    told_ids: list[int] = field(default_factory=list)


@dataclass(frozen=True)
class _Task:
    candidates: tuple[Any, ...]
    alone: bool = False  # nothing else could run in its pool: a lost worker was its own doing

    @property
    def ids(self) -> list[int]:
        return [c.id for c in self.candidates]


def run(
    optimizer: Any,
    evaluator_or_func: Evaluator | Callable[[np.ndarray], Any],
    *,
    executor: cf.Executor | Any | None = None,
    asynchronous: bool = False,
    max_in_flight: int | None = None,
    retries: int = 1,
    progress: Callable[[RunEvent], None] | None = None,
) -> RunStats:
    """Evaluate the optimizer's candidates in parallel until ``optimizer.stop()`` is truthy.

    Generational mode (default): submit what ``ask()`` returns and tell each result as it
    completes. Asynchronous mode: keep ``max_in_flight`` evaluations running, asking for a new
    candidate whenever one is told (with ``TAOptimizer(mode="steady-state")``). Once ``stop()``
    is truthy nothing more is asked and the running evaluations are waited for and told. A
    candidate whose worker was lost (or whose future was cancelled behind the run's back) is
    run again (alone); a loss while it ran alone counts
    against ``retries``, after which it is told as a failure. No candidate is told twice. On KeyboardInterrupt (or any error of the machinery)
    results already computed are told (a serial batch is evaluated before it is told),
    outstanding evaluations are cancelled, told results stay in the archive, running
    candidates stay pending, and the exception is re-raised. Details: "Parallel runs" in
    ``docs/guide/parallel-and-distributed.md``.

    Args:
        optimizer: an ask/tell optimizer (see the module docstring).
        evaluator_or_func: an :class:`~tao_opt.adapters.evaluators.Evaluator` or a
            callable ``f(x) -> float`` (wrapped in a ``FunctionEvaluator``).
        executor: any ``concurrent.futures.Executor`` or a ``dask.distributed.Client``
            (wrapped in a :class:`~tao_opt.adapters.dask.DaskExecutor`); None for a
            ``ProcessPoolExecutor`` with one process per CPU, created and shut down
            here. A user's executor is never shut down.
        asynchronous: the asynchronous (steady-state) mode described above.
        max_in_flight: the most candidates evaluated at once; default: the number
            of workers in asynchronous mode, unlimited (all that ``ask`` returns) in
            generational mode.
        retries: how many times a candidate whose worker was lost while it ran alone is resubmitted.
        progress: called with a :class:`RunEvent` after each told result.

    Returns:
        :class:`RunStats`.

    Raises:
        TypeError: an argument of the wrong kind (the message names it), an
            objective that cannot be pickled for a process pool, or a future of the
            executor that holds something other than the task's list of EvalResult
            (the message names the executor and the type it held).
        ValueError: ``max_in_flight`` or ``retries`` out of range.
        RuntimeError: the optimizer returned no candidate while nothing was running
            and it did not want to stop (it would wait forever), or the user's executor
            refused a (re)submission (e.g. it was shut down, which cancels its queued
            evaluations; they are run again first).
        KeyboardInterrupt: re-raised after the clean-up above.
    """
    _check_optimizer(optimizer)
    evaluator = as_evaluator(evaluator_or_func)
    max_in_flight = _check_count(max_in_flight, "max_in_flight", minimum=1, allow_none=True)
    retries = _check_count(retries, "retries", minimum=0)
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be callable or None, got {type(progress).__name__} {progress!r}")
    executor = _as_executor(executor)
    if executor is None or isinstance(executor, cf.ProcessPoolExecutor):
        check_picklable(evaluator)
    handle = ExecutorHandle(executor)
    if asynchronous and max_in_flight is None:
        max_in_flight = handle.workers
    if asynchronous and getattr(optimizer, "mode", None) == "generational":
        logger.warning(
            "asynchronous=True with a generational optimizer: workers wait at each generation's end; "
            "use TAOptimizer(mode='steady-state')"
        )
    driver = _Driver(optimizer, evaluator, handle, max_in_flight, retries, progress)
    completed = False
    try:
        stats = driver.loop()
        completed = True
        return stats
    finally:
        if completed:
            handle.close()
        else:  # KeyboardInterrupt or an error: stop what runs, keep the archive as it is
            driver.abort()


class _Driver:
    """The state of one :func:`run`: futures in flight, attempts per candidate, told ids."""

    def __init__(
        self,
        optimizer: Any,
        evaluator: Evaluator,
        handle: ExecutorHandle,
        max_in_flight: int | None,
        retries: int,
        progress: Callable[[RunEvent], None] | None,
    ) -> None:
        self.optimizer = optimizer
        self.evaluator = evaluator
        self.handle = handle
        self.max_in_flight = max_in_flight
        self.retries = retries
        self.progress = progress
        self.in_flight: dict[cf.Future, _Task] = {}
        self.attempts: dict[int, int] = {}
        self.losses: dict[int, int] = {}  # lost workers while the candidate ran alone
        self.quarantine: list[Any] = []  # candidates lost beside others: run again one at a time
        self.told: set[int] = set()
        self.stats = RunStats()
        self.batch_size = getattr(evaluator, "batch_size", 1)

    # --- main loop ------------------------------------------------------------------------

    def loop(self) -> RunStats:
        start = time.monotonic()
        decision = None
        while True:
            if self.quarantine:
                self._fill()  # candidates of a lost worker first, whatever stop() says: they are pending
            elif not decision:
                decision = self.optimizer.stop()
                if not decision:
                    self._fill()
            if not self.in_flight and not self.quarantine:
                if decision:
                    break
                raise RuntimeError(
                    "the optimizer returned no candidate while no evaluation was running and stop() was false; "
                    f"its pending candidates: {[c.id for c in getattr(self.optimizer, 'pending', [])]}"
                )
            done = self._wait()
            for future in sorted(done, key=lambda f: self.in_flight[f].ids[0]):  # one order for what completed together
                self._complete(future)
        self.stats.decision = decision
        self.stats.wall_time = time.monotonic() - start
        logger.info(
            "run finished: %d results told (%d failed, %d resubmitted) in %.1f s",
            self.stats.n_told,
            self.stats.n_failed,
            self.stats.n_resubmitted,
            self.stats.wall_time,
        )
        return self.stats

    def _wait(self) -> set[cf.Future]:
        """The futures in flight that completed (at least one), cancelled ones included.

        A future cancelled by someone else (``Future.cancel()``, e.g. by
        ``ThreadPoolExecutor.shutdown(cancel_futures=True)`` in another thread) is CANCELLED but
        never notified, and ``cf.wait`` does not return for it: the wait is cut in rounds of
        ``_CANCEL_POLL`` seconds, each looking for such futures.
        """
        futures = list(self.in_flight)
        while True:
            cancelled = {f for f in futures if f.cancelled()}
            done, _ = cf.wait(futures, timeout=0 if cancelled else _CANCEL_POLL, return_when=cf.FIRST_COMPLETED)
            done |= cancelled
            if done:
                return done

    def abort(self) -> None:
        # results already computed are told first: a serial run evaluates a whole batch before it tells,
        # and an interrupt in the 37th evaluation lost the 36 before it (nothing done is lost on a crash)
        done = [f for f in self.in_flight if f.done() and not f.cancelled()]
        for future in sorted(done, key=lambda f: self.in_flight[f].ids[0]):
            try:
                self._complete(future)
            except BaseException as exc:  # noqa: BLE001 (a worker's own interrupt or a second Ctrl-C: cancel anyway)
                logger.warning(
                    "run interrupted: a completed result could not be told (%s: %s)", type(exc).__name__, exc
                )
                self.in_flight.pop(future, None)
                if not isinstance(exc, Exception):
                    break  # an interrupt: what is still running is cancelled below, then the first one propagates
        pending = list(self.in_flight)
        logger.warning("run interrupted: cancelling %d outstanding evaluation(s)", len(pending))
        self.handle.abort(pending)
        self.in_flight.clear()

    # --- asking and submitting ------------------------------------------------------------------

    def _n_running(self) -> int:
        return sum(len(task.candidates) for task in self.in_flight.values())

    def _fill(self) -> None:
        if self.quarantine:
            if not self.in_flight:
                self._submit(_Task((self.quarantine.pop(0),), alone=True))
            return
        if self.max_in_flight is None:
            candidates = list(self.optimizer.ask())
        else:
            free = self.max_in_flight - self._n_running()
            if free <= 0:
                return
            candidates = list(self.optimizer.ask(free))
        size = self.batch_size or max(len(candidates), 1)
        alone = self.max_in_flight == 1 and len(candidates) == 1 and size == 1 and not self.in_flight
        for i in range(0, len(candidates), size):
            self._submit(_Task(tuple(candidates[i : i + size]), alone=alone))

    def _submit(self, task: _Task) -> None:
        for cid in task.ids:
            self.attempts[cid] = self.attempts.get(cid, 0) + 1
        X = np.array([np.asarray(c.x, dtype=float) for c in task.candidates])
        future = self.handle.submit(evaluate_task, self.evaluator, X, task.ids)
        self.in_flight[future] = task

    # --- results ----------------------------------------------------------------------------

    def _complete(self, future: cf.Future) -> None:
        task = self.in_flight.pop(future)
        try:
            results = future.result()
        except cf.CancelledError as exc:  # cancelled behind our back (e.g. the client closed)
            self._lost(task, exc)
            return
        except self.handle.lost_errors as exc:
            self._lost(task, exc)
            return
        _check_results(results, self.handle.executor, self.evaluator)
        if len(results) != len(task.candidates):
            raise RuntimeError(
                f"evaluator {self.evaluator!r} returned {len(results)} results for {len(task.candidates)} candidates"
            )
        for candidate, result in zip(task.candidates, results):
            self._tell(candidate, result)

    def _lost(self, task: _Task, exc: BaseException) -> None:
        why = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        # A broken process pool fails every evaluation running in it, not only the one that killed
        # it. Only a loss while the candidate ran alone (or a loss of its own task, as Dask's
        # KilledWorker) costs it an attempt; the others are run again one at a time, so that a
        # culprit beside them is found without failing them. The resubmission rebuilds the pool
        # (ExecutorHandle.submit).
        own = task.alone or (len(task.candidates) == 1 and not isinstance(exc, cf.BrokenExecutor))
        for candidate in task.candidates:
            if own:
                self.losses[candidate.id] = self.losses.get(candidate.id, 0) + 1
            lost = self.losses.get(candidate.id, 0)
            if lost > self.retries:
                reason = f"worker lost during evaluation ({lost} attempt{'s' if lost > 1 else ''}): {why}"
                self._tell(candidate, EvalResult.failed(reason))
                continue
            logger.warning(
                "worker lost while evaluating candidate %d (%s): evaluating it again%s",
                candidate.id,
                why,
                "" if own else ", alone",
            )
            self.stats.n_resubmitted += 1
            self.quarantine.append(candidate)

    def _tell(self, candidate: Any, result: EvalResult) -> None:
        if candidate.id in self.told:  # never tell twice (defensive: a stray duplicate completion)
            logger.warning("candidate %d already told: ignoring a second result", candidate.id)
            return
        if result.ok:
            self.optimizer.tell(candidate, result.value)
        else:
            self.optimizer.tell_failure(candidate, result.failure)
            self.stats.n_failed += 1
        self.told.add(candidate.id)
        self.stats.n_told += 1
        self.stats.told_ids.append(candidate.id)
        if self.progress is not None:
            self.progress(RunEvent(candidate, result, self.stats.n_told, self.stats.n_failed, self._n_running()))


# --- validation --------------------------------------------------------------------------------


def _check_results(results: Any, executor: Any, evaluator: Evaluator) -> None:
    """``results``, what a future held, must be the list of EvalResult that ``evaluate_task`` returns."""
    if isinstance(results, (list, tuple)):
        wrong = sorted({type(r).__name__ for r in results if not isinstance(r, EvalResult)})
        if not wrong:
            return
        got = f"a {type(results).__name__} holding {', '.join(wrong)}"
    else:
        got = f"{type(results).__name__} {results!r:.80}"
    raise TypeError(
        f"a future of the executor {executor!r} held {got}, not the list of EvalResult that the task returns "
        f"(an executor must hand back the task's own return value; the evaluator {evaluator!r} must return "
        "EvalResult from evaluate and evaluate_batch); the candidates not told stay pending"
    )


def _check_optimizer(optimizer: Any) -> None:
    missing = [name for name in ("ask", "tell", "tell_failure", "stop") if not callable(getattr(optimizer, name, None))]
    if missing:
        raise TypeError(
            f"optimizer must be an ask/tell optimizer with ask, tell, tell_failure and stop; "
            f"{type(optimizer).__name__} lacks {missing}"
        )


def _as_executor(executor: Any) -> cf.Executor | None:
    """A ``dask.distributed.Client`` becomes a DaskExecutor; anything else is checked by ExecutorHandle."""
    if (
        executor is not None
        and type(executor).__module__.startswith("distributed")
        and hasattr(executor, "get_executor")
    ):
        from .dask import DaskExecutor

        return DaskExecutor(executor)
    return executor


def _check_count(value: Any, argument: str, *, minimum: int, allow_none: bool = False) -> Any:
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        suffix = " or None" if allow_none else ""
        raise ValueError(f"{argument} must be an integer >= {minimum}{suffix}, got {value!r}")
    return int(value)
