"""What one evaluation of the objective returns, whatever ran it."""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

__all__ = [
    "EvalResult",
    "evaluate_safely",
    "as_objective_value",
    "unusable_value_reason",
    "check_picklable",
    "MAX_OBJECTIVE_MAGNITUDE",
]

logger = logging.getLogger("tao_opt.evaluation")


@dataclass(frozen=True)
class EvalResult:
    """The outcome of one evaluation.

    Attributes:
        value: the objective value (finite float), or None when it failed.
        failure: the reason it failed (exception text, timeout, exit code...),
            or None when it succeeded.
        wall_time: elapsed wall-clock time of the evaluation, seconds.
    """

    value: float | None
    failure: str | None = None
    wall_time: float = 0.0

    @property
    def ok(self) -> bool:
        """True when the evaluation produced a finite value."""
        return self.failure is None

    @classmethod
    def success(cls, value: float, wall_time: float = 0.0) -> "EvalResult":
        """A successful result; a non-finite value becomes a failure."""
        number = as_objective_value(value)
        if number is None:
            return cls(None, unusable_value_reason(value), wall_time)
        return cls(number, None, wall_time)

    @classmethod
    def failed(cls, reason: str, wall_time: float = 0.0) -> "EvalResult":
        """A failed result with its reason."""
        return cls(None, str(reason), wall_time)


#: Largest objective magnitude accepted: squares and sums of squares of larger values (the basin fit,
#: the stages' regressions) overflow float64. A larger value is a failure, like NaN.
MAX_OBJECTIVE_MAGNITUDE = 1e150


def unusable_value_reason(value: Any) -> str:
    """Why a returned ``value`` that :func:`as_objective_value` turned into None is a failure: None, a
    non-finite value, or a finite magnitude above :data:`MAX_OBJECTIVE_MAGNITUDE` (said as such)."""
    if value is None:
        return "objective returned None"
    try:
        number = float(value)
    except (TypeError, ValueError):
        return f"objective returned {value!r}, not a number"
    if math.isfinite(number):
        return (
            f"objective returned {value!r}, beyond the largest magnitude accepted ({MAX_OBJECTIVE_MAGNITUDE:g}: "
            "the analysis squares values)"
        )
    return f"objective returned a non-finite value {value!r}"


def as_objective_value(value: Any, where: str = "objective value") -> float | None:
    """Convert a told or returned ``value`` to a float; None, NaN, infinities and magnitudes above
    :data:`MAX_OBJECTIVE_MAGNITUDE` (1e150) give None (a failure).

    The one value rule of tao-opt (the GA, the stages, the stoppers and the
    evaluators apply it): accepted are Python ``int``/``float``, numpy integer
    and floating scalars, and numpy arrays of those dtypes with exactly one
    element (0-d or shape ``(1,)``).

    Raises:
        TypeError: a bool, a string, bytes, a complex number, a (numpy)
            timedelta or datetime, an array of several values or of another
            dtype, or any other object; the message starts with ``where``
            (e.g. ``"candidate 12"``).
        ValueError: an integer too large for a float (e.g. ``10**400``).
    """
    if type(value) is float:  # the common case, checked first: this runs once per told result
        return value if abs(value) <= MAX_OBJECTIVE_MAGNITUDE else None  # NaN fails the comparison too
    if value is None:
        return None
    if isinstance(value, np.ndarray):
        if value.size != 1 or value.dtype.kind not in "iuf":
            raise TypeError(
                f"{where}: must be a real number, got an array of dtype {value.dtype} and shape {value.shape}"
            )
        value = value.reshape(()).item()
    if isinstance(value, (bool, np.bool_, np.timedelta64, np.datetime64)) or not isinstance(
        value, (int, float, np.integer, np.floating)
    ):
        raise TypeError(f"{where}: must be a real number, got {type(value).__name__} {value!r}")
    try:
        number = float(value)
    except OverflowError:
        raise ValueError(f"{where}: {value!r} is too large for a float") from None
    return number if abs(number) <= MAX_OBJECTIVE_MAGNITUDE else None


def evaluate_safely(func: Callable[[np.ndarray], Any], x: np.ndarray) -> EvalResult:
    """Call ``func(x)`` and wrap the outcome; an exception becomes a failure.

    The failure reason is ``"<ExceptionType>: <message>"``. A returned value
    that is not a real number is a failure too (its type is named). ``sys.exit()``
    in the objective is a failure as well (it would end a worker and hang a
    parallel run); ``KeyboardInterrupt`` still ends the run.
    """
    start = time.perf_counter()
    try:
        raw = func(x)
    except (Exception, SystemExit) as exc:  # the objective is user code: any error is this candidate's failure
        elapsed = time.perf_counter() - start
        logger.debug("evaluation raised %s: %s", type(exc).__name__, exc)
        return EvalResult.failed(f"{type(exc).__name__}: {exc}", elapsed)
    elapsed = time.perf_counter() - start
    try:
        return EvalResult.success(raw, elapsed)
    except (TypeError, ValueError) as exc:
        return EvalResult.failed(str(exc), elapsed)


def check_picklable(func: Any) -> None:
    """Fail early when a process pool could not receive ``func``.

    A process pool sends the objective to its workers by pickling it (transport
    only: nothing is ever loaded from a file). Finding out from the first
    submitted future would leave candidates asked and a pool half torn down.

    Raises:
        TypeError: ``func`` cannot be pickled (a lambda, a closure, a local class).
    """
    import pickle

    try:
        pickle.dumps(func)
    except Exception as exc:  # PicklingError, AttributeError, TypeError: all mean the same here
        raise TypeError(
            f"the objective cannot be sent to a process pool ({type(exc).__name__}: {exc}); define it at module "
            "level, or pass executor=concurrent.futures.ThreadPoolExecutor(...) for a lambda or closure"
        ) from None
