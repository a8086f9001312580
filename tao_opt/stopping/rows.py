"""Reading the monitor's history rows, shared by the stop rules.

A history row is a mapping or a :class:`~tao_opt.diagnostics.DiagnosticsRow`; the rules
read their fields through :func:`row_value` and share the stall test and the noise-source
test that every topology verdict needs.
"""

from __future__ import annotations

from typing import Any

from tao_opt.decisions import LOCAL_NOISE_SOURCES as DECISION_NOISE_SOURCES
from tao_opt.stopping.base import RunView

__all__ = ["row_value", "window_stall", "local_noise_known", "LOCAL_NOISE_SOURCES"]

#: Noise sources a verdict may decide with (``tao_opt.decisions.LOCAL_NOISE_SOURCES``).
LOCAL_NOISE_SOURCES = DECISION_NOISE_SOURCES


def row_value(row: Any, key: str, default: Any = None) -> Any:
    """Field ``key`` of a history row (a mapping or an object with attributes)."""
    if isinstance(row, dict):
        return row.get(key, default)
    value = getattr(row, key, None)
    if value is None:
        extra = getattr(row, "extra", None) or {}
        value = extra.get(key, default)
    return value


def local_noise_known(row: Any) -> bool:
    """Whether the row's N_L was measured where the decision is made (:data:`LOCAL_NOISE_SOURCES`)."""
    return row_value(row, "noise_source") in LOCAL_NOISE_SOURCES or bool(row_value(row, "deterministic", False))


def window_stall(run: RunView, rows: Any, k: int) -> tuple[float, float, float] | None:
    """``(N_L, improvement, best value)`` when the best value improved by at most the last row's
    N_L from the row before the last ``k`` to the last one (the user's sense), else None."""
    last, first = rows[-1], rows[-1 - k]
    noise = float(row_value(last, "noise_level"))
    b0, b1 = row_value(first, "best_value"), row_value(last, "best_value")
    if b0 is None or b1 is None:
        return None
    improvement = (float(b1) - float(b0)) if run.maximize else (float(b0) - float(b1))
    return (noise, improvement, float(b1)) if improvement <= noise else None
