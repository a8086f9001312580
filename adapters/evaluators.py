"""Evaluators: one interface over Python callables and external solvers.

Every evaluator returns :class:`tao_opt.evaluation.EvalResult` (a value, or a
failure with its reason, and the wall time in seconds), so the optimizer and the
runner treat a Python function, a vectorised surrogate and a CFD job alike.

An evaluator is any object with

* ``evaluate(x, *, candidate_id=None) -> EvalResult`` (one point, user units) and
* ``evaluate_batch(X, *, candidate_ids=None) -> list[EvalResult]`` (one result per row),

and an attribute ``batch_size``: how many points the runner hands it per call
(``1`` for one point at a time, ``None`` for "all the points asked at once").
``candidate_id`` is the archive id of the candidate; evaluators that do not need
it (functions) ignore it, the :class:`~tao_opt.adapters.external.SubprocessEvaluator`
uses it to name working directories.
"""

from __future__ import annotations

import logging
import time
from typing import Any, Callable, Protocol, Sequence, runtime_checkable

import numpy as np

from tao_opt.evaluation import EvalResult, as_objective_value, evaluate_safely, unusable_value_reason
from tao_opt.validation import check_int

__all__ = ["Evaluator", "BaseEvaluator", "FunctionEvaluator", "VectorizedEvaluator", "as_evaluator"]

logger = logging.getLogger("tao_opt.adapters")


@runtime_checkable
class Evaluator(Protocol):
    """What the runner needs from an evaluator (see the module docstring)."""

    batch_size: int | None

    def evaluate(self, x: np.ndarray, *, candidate_id: int | None = None) -> EvalResult:
        """Evaluate one point ``x`` (shape ``(N,)``, user units)."""
        ...

    def evaluate_batch(self, X: np.ndarray, *, candidate_ids: Sequence[int] | None = None) -> list[EvalResult]:
        """Evaluate the rows of ``X`` (shape ``(M, N)``); one result per row, in order."""
        ...


class BaseEvaluator:
    """Base class: ``evaluate_batch`` evaluates the rows one by one with ``evaluate``."""

    batch_size: int | None = 1

    def evaluate(self, x: np.ndarray, *, candidate_id: int | None = None) -> EvalResult:
        raise NotImplementedError

    def evaluate_batch(self, X: np.ndarray, *, candidate_ids: Sequence[int] | None = None) -> list[EvalResult]:
        """Evaluate each row of ``X`` in turn.

        Raises:
            ValueError: ``X`` is not 2-D, or ``candidate_ids`` has a length other than ``len(X)``.
        """
        X = _as_batch(X)
        ids = _check_ids(candidate_ids, len(X))
        return [self.evaluate(row, candidate_id=cid) for row, cid in zip(X, ids)]


class FunctionEvaluator(BaseEvaluator):
    """Evaluate a Python callable ``func(x) -> float``, one point at a time.

    ``x`` is a fresh float array of shape ``(N,)`` in user units (the function may
    modify it). An exception raised by ``func``, or a returned value that is not a
    finite real number, becomes a failed result whose reason names the exception or
    the value; nothing propagates.

    To run in a process pool or on Dask, ``func`` must be picklable: a function
    defined at module level (not a lambda or a local function).

    Raises:
        TypeError: ``func`` is not callable.
    """

    batch_size: int | None = 1

    def __init__(self, func: Callable[[np.ndarray], Any]) -> None:
        if not callable(func):
            raise TypeError(f"func must be callable, got {type(func).__name__} {func!r}")
        self.func = func

    def evaluate(self, x: np.ndarray, *, candidate_id: int | None = None) -> EvalResult:
        """Call ``func`` on a copy of ``x``; never raises for the objective's own errors."""
        return evaluate_safely(self.func, np.array(x, dtype=float))

    def __repr__(self) -> str:
        return f"FunctionEvaluator({_name(self.func)})"


class VectorizedEvaluator(BaseEvaluator):
    """Evaluate a vectorised callable ``func(X) -> values`` on a batch of points in one call.

    ``X`` has shape ``(M, N)`` (one point per row, user units); ``func`` returns M
    values (a sequence or an array of shape ``(M,)`` or ``(M, 1)``). A value that is
    None, NaN, infinite or not a real number fails its own row only. An exception,
    or a return of the wrong length, fails the whole batch with that reason. Each
    row's ``wall_time`` is the batch's wall time divided by M (seconds), so that
    summed wall times stay the real cost.

    Args:
        func: the vectorised objective.
        batch_size: the largest number of points per call the runner should send
            (``None``: every point asked at once).

    Raises:
        TypeError: ``func`` is not callable.
        ValueError: ``batch_size`` is not an integer >= 1 or None.
    """

    def __init__(self, func: Callable[[np.ndarray], Any], *, batch_size: int | None = None) -> None:
        if not callable(func):
            raise TypeError(f"func must be callable, got {type(func).__name__} {func!r}")
        self.func = func
        self.batch_size = _check_batch_size(batch_size)

    def evaluate(self, x: np.ndarray, *, candidate_id: int | None = None) -> EvalResult:
        """Evaluate one point as a batch of one."""
        x = np.asarray(x, dtype=float)
        if x.ndim != 1:
            raise ValueError(f"x must be a 1-D array, got shape {x.shape}")
        ids = None if candidate_id is None else [candidate_id]
        return self.evaluate_batch(x[None, :], candidate_ids=ids)[0]

    def evaluate_batch(self, X: np.ndarray, *, candidate_ids: Sequence[int] | None = None) -> list[EvalResult]:
        """Call ``func`` once on all rows of ``X``.

        Raises:
            ValueError: ``X`` is not 2-D, or ``candidate_ids`` has the wrong length.
                (The objective's own errors never raise: they fail the batch.)
        """
        X = _as_batch(X)
        _check_ids(candidate_ids, len(X))
        n = len(X)
        if n == 0:
            return []
        start = time.perf_counter()
        try:
            raw = self.func(X.copy())
        except (Exception, SystemExit) as exc:  # user code: any error fails this batch (sys.exit too)
            share = (time.perf_counter() - start) / n
            reason = f"vectorised objective raised {type(exc).__name__}: {exc}"
            logger.debug("batch of %d failed: %s", n, reason)
            return [EvalResult.failed(reason, share) for _ in range(n)]
        share = (time.perf_counter() - start) / n
        values, problem = _batch_values(raw, n)
        if problem is not None:
            logger.debug("batch of %d failed: %s", n, problem)
            return [EvalResult.failed(problem, share) for _ in range(n)]
        return [_one_result(v, share) for v in values]

    def __repr__(self) -> str:
        return f"VectorizedEvaluator({_name(self.func)}, batch_size={self.batch_size})"


def as_evaluator(obj: Any) -> Evaluator:
    """Return ``obj`` itself when it is an evaluator, else wrap a callable in :class:`FunctionEvaluator`.

    Raises:
        TypeError: ``obj`` is neither an evaluator nor callable.
    """
    if isinstance(obj, Evaluator):
        return obj
    if callable(obj):
        return FunctionEvaluator(obj)
    raise TypeError(
        "evaluator must be an Evaluator (with evaluate/evaluate_batch) or a callable f(x) -> float, "
        f"got {type(obj).__name__} {obj!r}"
    )


# --- helpers ---------------------------------------------------------------------------------


def _batch_values(raw: Any, n: int) -> tuple[list[Any], str | None]:
    """The M values of a vectorised return, or the reason the whole batch is unusable."""
    if isinstance(raw, np.ma.MaskedArray):  # a masked value is no value: that row fails
        raw = np.ma.filled(raw.astype(float), np.nan)
    try:
        arr = np.asarray(raw, dtype=object)
    except Exception as exc:  # ragged or exotic return values
        return [], f"vectorised objective returned an unusable {type(raw).__name__}: {exc}"
    if arr.ndim == 2 and arr.shape[1] == 1:
        arr = arr[:, 0]
    if arr.ndim != 1:
        return [], f"vectorised objective must return {n} values (one per row), got shape {arr.shape}"
    if len(arr) != n:
        return [], f"vectorised objective returned {len(arr)} values for a batch of {n} points"
    return list(arr), None


def _one_result(value: Any, wall_time: float) -> EvalResult:
    try:
        number = as_objective_value(value)
    except (TypeError, ValueError) as exc:  # not a number, or an integer too large for a float: this row only
        return EvalResult.failed(str(exc), wall_time)
    if number is None:
        return EvalResult.failed(unusable_value_reason(value), wall_time)
    return EvalResult(number, None, wall_time)


def _as_batch(X: Any) -> np.ndarray:
    arr = np.array(X, dtype=float)
    if arr.ndim != 2:
        raise ValueError(f"X must be a 2-D array (one point per row), got shape {arr.shape}")
    return arr


def _check_ids(candidate_ids: Sequence[int] | None, n: int) -> list[int | None]:
    if candidate_ids is None:
        return [None] * n
    ids: list[int | None] = list(candidate_ids)
    if len(ids) != n:
        raise ValueError(f"candidate_ids must hold one id per row ({n}), got {len(ids)}")
    return ids


def _check_batch_size(batch_size: Any) -> int | None:
    if batch_size is None:
        return None
    check_int("batch_size", batch_size, minimum=1, allow_none=True)
    return int(batch_size)


def _name(func: Any) -> str:
    return getattr(func, "__qualname__", None) or repr(func)
