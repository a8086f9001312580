"""Resolution convergence: stop a noise-free run whose elite agrees with its best value to the tolerance.

On a deterministic objective (exact repeats, or the user's ``noise_level=0``) the
monitor's N_L is the relative tolerance ``1e-9 max(|best|, ptp(elite))`` (pycma's ``tolfun``
idea). Once the elite's mean agrees with the best value to a few N_L, the data is a
plateau at the analysis's resolution: no maximum can stand out there (the paper's
maxima need *lower* neighbours), and the GA's elite has collapsed onto one point,
from where only mutation moves it. The run's answer is then the best point.
"""

from __future__ import annotations

import math

from tao_opt.stopping.base import RunView, StopReason, StopRule
from tao_opt.stopping.rows import row_value, window_stall
from tao_opt.validation import check_int, check_number

__all__ = ["ResolutionConvergence"]


class ResolutionConvergence(StopRule):
    """Stop when, for ``generations`` rows of a noise-free run, the elite agrees with the best value.

    A row *agrees* when it is deterministic (``deterministic`` true: the monitor found
    exact repeats or the user gave ``noise_level=0``), has a noise level N_L > 0 (the
    relative tolerance) and ``0 < |best_value - elite_mean| <= factor * N_L`` (exact ties
    are a flat region of the objective, not a converged elite). The rule says
    stop when the last ``generations`` rows agree and the best value improved by at
    most N_L across them. Noisy runs never agree.

    Args:
        generations: k, consecutive agreeing generations (integer >= 1, default 2).
        factor: how many N_L the elite's mean may lie from the best value (a finite
            number > 0, default 10: the elite's values agree to about 8 significant digits).

    Raises:
        ValueError: an argument out of range (the message names it).
    """

    name = "resolution-reached"

    def __init__(self, *, generations: int = 2, factor: float = 10.0) -> None:
        self.factor = check_number("factor", factor, minimum=0, strict=True)
        self.generations = check_int("generations", generations, minimum=1)

    def _spread(self, row: object) -> tuple[float, float] | None:
        """(|best - elite mean|, N_L) of an agreeing row, else None."""
        if not row_value(row, "deterministic", False):
            return None
        noise, best, mean = (row_value(row, k) for k in ("noise_level", "best_value", "elite_mean"))
        if noise is None or best is None or mean is None:
            return None
        noise, spread = float(noise), abs(float(best) - float(mean))
        if not (math.isfinite(noise) and noise > 0 and math.isfinite(spread)) or spread > self.factor * noise:
            return None
        if spread == 0.0:  # exact ties: a flat region of the objective (a plateau off a needle), not convergence
            return None
        return spread, noise

    def check(self, run: RunView) -> StopReason | None:
        """A reason when the last ``generations`` rows agree and the best value stalled (<= N_L), else None."""
        rows = list(run.history)
        k = self.generations
        if len(rows) < k + 1:
            return None
        spreads = [self._spread(row) for row in rows[-k:]]
        if any(s is None for s in spreads):
            return None
        stalled = window_stall(run, rows, k)
        if stalled is None:
            return None
        noise, improvement, best = stalled
        spread = spreads[-1][0]  # type: ignore[index]
        return StopReason(
            self.name,
            (
                f"noise-free: for {k} consecutive generation{'s' if k > 1 else ''} the mean of the "
                f"{row_value(rows[-1], 'elite_size')} best points lay within {spread:.3g} <= {self.factor:g} N_L of the "
                f"best value {best:.10g} (N_L = {noise:.3g}, the relative tolerance) and the best value improved by "
                f"{improvement:.3g}: the elite has converged to the tolerance"
            ),
            {
                "generations": k,
                "noise_level": noise,
                "elite_spread": spread,
                "improvement": improvement,
                "best_value": best,
            },
        )
