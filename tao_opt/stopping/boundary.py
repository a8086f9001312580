"""Boundary convergence: stop the GA when the best point stays one-sided or on the bounds.

A best point on the boundary of the sampled data (one-sided) or of the box
is the paper's signal that better values lie outside: the GA cannot resolve a
maximum there, and the run's next step is a ridgeline extrapolation (room in
the box) or an expansion of the bounds (no room).
"""

from __future__ import annotations

import math

from tao_opt.stopping.base import RunView, StopReason, StopRule
from tao_opt.stopping.rows import local_noise_known, row_value, window_stall
from tao_opt.validation import check_int

__all__ = ["BoundaryConvergence"]

_VERDICTS = ("ridgeline-extrapolation", "expand-bounds")


class BoundaryConvergence(StopRule):
    """Stop when, for ``generations`` consecutive generations, the verdict is one-sided.

    A generation *agrees* when its history row has a noise level N_L (>= 0)
    measured near the best point, recommends ``ridgeline-extrapolation`` or
    ``expand-bounds`` (the best point is one-sided, or the data rises into a
    face of the box), and the basin test's fit finds the best points' values
    smooth (``basin_smooth``) and rising across the best point (``basin_sloped``). The rule
    says stop when the last ``generations`` rows agree and the best value
    improved by at most N_L (the last row's) across them.

    Args:
        generations: k, consecutive agreeing generations (integer >= 1, default 2).

    Raises:
        ValueError: ``generations`` out of range.
    """

    name = "boundary-convergence"

    def __init__(self, *, generations: int = 2) -> None:
        check_int("generations", generations, minimum=1)
        self.generations = generations

    def check(self, run: RunView) -> StopReason | None:
        """A reason when the last ``generations`` rows agree and the best value stalled (<= N_L), else None."""
        rows = list(run.history)
        k = self.generations
        if len(rows) < k + 1:
            return None
        for row in rows[-k:]:
            noise = row_value(row, "noise_level")
            if noise is None or not (math.isfinite(float(noise)) and float(noise) >= 0):
                return None
            if row_value(row, "recommendation") not in _VERDICTS:
                return None
            if not local_noise_known(row):
                return None
            if not row_value(row, "basin_smooth", False):
                return None  # the best points' values must be a smooth function there (the basin test's fit)
            if not row_value(row, "basin_sloped", False):
                return None  # and rise significantly across the best point (else the noise decides the side)
        last = rows[-1]
        stalled = window_stall(run, rows, k)
        if stalled is None:
            return None
        noise, improvement, b1 = stalled
        verdict = row_value(last, "recommendation")
        message = (
            f"for {k} consecutive generation{'s' if k > 1 else ''} the best point was one-sided "
            f"({row_value(last, 'best_location')}; verdict {verdict}) and the best value improved by "
            f"{improvement:.3g} <= N_L = {noise:.3g}"
        )
        return StopReason(
            self.name,
            message,
            {
                "generations": k,
                "recommendation": verdict,
                "noise_level": noise,
                "improvement": improvement,
                "best_value": float(b1),
            },
        )
