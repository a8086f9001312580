"""Executor plumbing for :func:`tao_opt.adapters.run`: any ``concurrent.futures.Executor``.

The runner submits module-level tasks (:func:`evaluate_task`) to an executor and
waits on ``concurrent.futures`` futures, so a ``ProcessPoolExecutor``, a
``ThreadPoolExecutor``, :class:`~tao_opt.adapters.dask.DaskExecutor` or any other
``Executor`` subclass work the same way.

What a process pool requires (the default on one machine):

* the script that calls ``run`` guards its entry point with
  ``if __name__ == "__main__":`` (worker processes import the main module under
  the ``spawn`` and ``forkserver`` start methods);
* the objective (and the evaluator holding it) is picklable: a function defined at
  module level, not a lambda, a local function or a bound method of an object
  holding open files or sockets.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import os
from typing import Any, Callable, Sequence

import numpy as np

from tao_opt.evaluation import EvalResult

from .evaluators import Evaluator

__all__ = [
    "InlineExecutor",
    "evaluate_task",
    "default_executor",
    "executor_workers",
    "lost_worker_errors",
    "ExecutorHandle",
]

logger = logging.getLogger("tao_opt.adapters")


def evaluate_task(evaluator: Evaluator, X: np.ndarray, ids: Sequence[int]) -> list[EvalResult]:
    """The unit of work sent to an executor: evaluate the rows of ``X`` (ids ``ids``).

    Module-level so that process pools and Dask can pickle it. One row goes to
    ``evaluator.evaluate``, several to ``evaluator.evaluate_batch``.
    """
    if len(ids) == 1:
        return [evaluator.evaluate(X[0], candidate_id=ids[0])]
    return list(evaluator.evaluate_batch(X, candidate_ids=list(ids)))


class InlineExecutor(cf.Executor):
    """An executor that runs each task at once, in the calling thread (serial evaluation).

    The driver of :func:`tao_opt.maximize` without an ``executor``: the same loop as a
    parallel run, with nothing to pickle and no process to start.
    """

    n_workers = 1

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future:
        future: cf.Future = cf.Future()
        future.set_running_or_notify_cancel()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 (the future carries it, as a pool's would)
            if isinstance(exc, (KeyboardInterrupt, SystemExit)):
                raise
            future.set_exception(exc)
        return future


def default_executor(max_workers: int | None = None) -> cf.ProcessPoolExecutor:
    """A process pool with ``max_workers`` processes (default: the number of CPUs)."""
    return cf.ProcessPoolExecutor(max_workers=max_workers)


def executor_workers(executor: cf.Executor) -> int:
    """How many evaluations ``executor`` runs at once (its ``n_workers`` or ``_max_workers``; else the CPU count)."""
    for attribute in ("n_workers", "_max_workers"):
        value = getattr(executor, attribute, None)
        if isinstance(value, int) and value > 0:
            return value
    return os.cpu_count() or 1


def lost_worker_errors(executor: cf.Executor) -> tuple[type[BaseException], ...]:
    """The exception types meaning "the worker running this task is gone", not "the task is wrong".

    ``concurrent.futures.BrokenExecutor`` (a process pool whose worker died), plus the
    executor's own ``lost_worker_errors`` attribute when it has one (Dask's ``KilledWorker``).
    """
    extra = tuple(getattr(executor, "lost_worker_errors", ()))
    return (cf.BrokenExecutor, *extra)


class ExecutorHandle:
    """The executor a run submits to; it owns (and may rebuild) the default process pool.

    A ``ProcessPoolExecutor`` whose worker died is broken for good: when the handle
    created it, it replaces it by a fresh pool; a user's executor is never replaced
    (nor shut down).

    Args:
        executor: the user's executor, or None for a fresh process pool.
        factory: builds the default executor.
    """

    def __init__(self, executor: cf.Executor | None, factory: Callable[[], cf.Executor] = default_executor) -> None:
        if executor is not None and not isinstance(executor, cf.Executor):
            raise TypeError(
                "executor must be a concurrent.futures.Executor (or a dask.distributed.Client), "
                f"got {type(executor).__name__} {executor!r}"
            )
        self.owned = executor is None
        self._factory = factory
        self.executor = factory() if executor is None else executor
        self.lost_errors = lost_worker_errors(self.executor)

    @property
    def workers(self) -> int:
        return executor_workers(self.executor)

    def submit(self, fn: Callable[..., Any], *args: Any) -> cf.Future:
        """Submit ``fn(*args)``; a broken pool is rebuilt first.

        A user's ``ProcessPoolExecutor`` that is broken (a worker died) is replaced by a
        pool of the same size, owned from then on (shut down at the end); the user's
        executor is left as it is. Any other broken user executor is reported.

        Raises:
            RuntimeError: a user's executor other than a process pool is broken, or it
                refused the task with a RuntimeError (e.g. it was shut down).
        """
        try:
            return self.executor.submit(fn, *args)
        except cf.BrokenExecutor as exc:
            if not self.owned:
                if not isinstance(self.executor, cf.ProcessPoolExecutor):
                    raise RuntimeError(
                        f"the executor {self.executor!r} is broken ({type(exc).__name__}: {exc}); "
                        "the candidates not told stay pending: resume with a working executor"
                    ) from exc
                workers = self.workers
                logger.warning(
                    "your process pool is broken (a worker died): the run goes on in a new pool of %d "
                    "workers, shut down at the end; your executor is left as it is",
                    workers,
                )
                self._factory = lambda: cf.ProcessPoolExecutor(max_workers=workers)
                self.executor = self._factory()
                self.owned = True
                return self.executor.submit(fn, *args)
            self.rebuild()
            return self.executor.submit(fn, *args)
        except RuntimeError as exc:  # after BrokenExecutor (a RuntimeError too): "cannot schedule ... after shutdown"
            if self.owned:
                raise
            raise RuntimeError(
                f"the executor {self.executor!r} refused an evaluation ({type(exc).__name__}: {exc}); was it shut "
                "down while the run used it? The candidates not told stay pending: resume with a working executor"
            ) from exc

    def rebuild(self) -> None:
        """Replace an owned, broken pool by a fresh one."""
        logger.warning("the process pool is broken (a worker died); starting a new one")
        self.executor.shutdown(wait=False, cancel_futures=True)
        self.executor = self._factory()

    def abort(self, futures: Sequence[cf.Future]) -> None:
        """Cancel ``futures``; when the pool is ours, also stop the evaluations already running."""
        for future in futures:
            future.cancel()
        if self.owned:
            _terminate_workers(self.executor)
            self.executor.shutdown(wait=False, cancel_futures=True)

    def close(self) -> None:
        """Shut down an owned executor (waits for nothing left running)."""
        if self.owned:
            self.executor.shutdown(wait=True, cancel_futures=True)


def _terminate_workers(executor: cf.Executor) -> None:
    """Stop a process pool's workers now (otherwise interpreter exit waits for running evaluations)."""
    terminate = getattr(executor, "terminate_workers", None)  # Python >= 3.14
    if callable(terminate):
        terminate()
        return
    processes = getattr(executor, "_processes", None)  # private before 3.14; guarded
    if isinstance(processes, dict):
        for process in list(processes.values()):
            try:
                process.terminate()
            except Exception:  # already gone
                pass
