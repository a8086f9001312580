"""Few-maxima convergence: stop the GA when a few separate maxima persist, stable over generations.

The counterpart of :class:`~tao_opt.stopping.topology.TopologyConvergence` for
the multistart hand-over: where that rule waits for exactly one persistent
interior maximum (then one gradient ascent finishes the job), this one stops
when between 2 and ``max_multistart`` interior maxima persist (the paper's
multimodal case: one ascent from each).
"""

from __future__ import annotations

import math
from typing import Any

from tao_opt.stopping.base import RunView, StopReason, StopRule
from tao_opt.stopping.rows import local_noise_known, row_value, window_stall
from tao_opt.validation import check_int

__all__ = ["FewMaximaConvergence"]


class FewMaximaConvergence(StopRule):
    """Stop when, for ``generations`` consecutive generations, 2..``max_multistart`` maxima persist.

    A generation *agrees* when its history row shows at least ``min_points``
    cleaned points (default ``5 (N + 1)``), a noise level N_L, a count
    ``persistent_exact`` of interior maxima persisting at ``eps = c N_L``
    between 2 and ``max_multistart``, the same count in every row of the
    window, a best point that is interior (``best_is_interior``), N_L measured
    near the best point, and a basin test at the best maximum that passes
    (``basin_fits``), unless one maximum persists in that basin model's metric
    (``persistent_metric`` 1: one basin's floor, which the single-maximum rule
    decides; design record 0024). The rule says stop when the last ``generations`` rows agree
    and the best value improved by at most N_L (the last row's; the relative
    tolerance on noise-free data) across them, so ``generations + 1``
    completed generations are needed.

    Args:
        generations: k, consecutive agreeing generations (integer >= 1, default 2).
        max_multistart: the most maxima that still get one ascent each (integer >= 2,
            default 5, the monitor's default).
        min_points: fewest cleaned points (default ``5 (N + 1)`` from ``run.space``).

    Raises:
        ValueError: an argument out of range (the message names it).
    """

    name = "few-maxima-convergence"

    def __init__(self, *, generations: int = 2, max_multistart: int = 5, min_points: int | None = None) -> None:
        check_int("generations", generations, minimum=1)
        check_int("max_multistart", max_multistart, minimum=2)
        check_int("min_points", min_points, minimum=1, allow_none=True)
        self.generations = generations
        self.max_multistart = max_multistart
        self.min_points = min_points

    def _count(self, run: RunView, row: Any) -> int | None:
        n_points = row_value(row, "n_points")
        space = getattr(run, "space", None)
        min_points = (
            self.min_points
            if self.min_points is not None
            else (5 * (space.dim + 1) if space is not None else row_value(row, "min_points"))
        )
        if n_points is None or (min_points is not None and int(n_points) < int(min_points)):
            return None
        noise = row_value(row, "noise_level")
        if noise is None or not (math.isfinite(float(noise)) and float(noise) >= 0):
            return None
        if not local_noise_known(row):
            return None
        count = row_value(row, "persistent_exact")
        if count is None or not 2 <= int(count) <= self.max_multistart:
            return None
        if not row_value(row, "best_is_interior", False):
            return None
        if not row_value(row, "basin_fits", False):
            return None  # the best maximum must lie in one smooth basin (see TopologyConvergence)
        if row_value(row, "persistent_metric") == 1:
            return None  # one basin's floor in the basin model's metric: the single-maximum rule's case (0024)
        return int(count)

    def check(self, run: RunView) -> StopReason | None:
        """A reason when the last ``generations`` rows agree and the best value stalled (< N_L), else None."""
        rows = list(run.history)
        k = self.generations
        if len(rows) < k + 1:
            return None
        counts = [self._count(run, row) for row in rows[-k:]]
        if any(c is None for c in counts) or len(set(counts)) != 1:
            return None
        last = rows[-1]
        stalled = window_stall(run, rows, k)
        if stalled is None:
            return None
        noise, improvement, b1 = stalled
        count = counts[-1]
        extremum = "maxima" if run.maximize else "minima"
        eps = row_value(last, "eps")
        source, method = row_value(last, "noise_source"), row_value(last, "noise_method")
        ratio = row_value(last, "basin_ratio")
        message = (
            f"for {k} consecutive generation{'s' if k > 1 else ''} {count} interior {extremum} persisted"
            + ("" if eps is None else f" at eps = {float(eps):.3g}")
            + f" (count: exact curve; N_L = {noise:.3g}, {source or 'estimated'}{', ' + str(method) if method else ''}; "
            f"{row_value(last, 'n_points')} points) and the best point is interior; a "
            f"{row_value(last, 'basin_model')} model of the {row_value(last, 'basin_points')} best points fits them "
            f"within the noise (residual {'' if ratio is None else f'{float(ratio):.2g} x '}noise sd); the best "
            f"value improved by {improvement:.3g} <= N_L: one local search from each"
        )
        figures = {
            "generations": k,
            "persistent_exact": count,
            "noise_level": noise,
            "improvement": improvement,
            "n_points": row_value(last, "n_points"),
            "max_multistart": self.max_multistart,
            "best_value": float(b1),
            "count": "exact",
            "eps": None if eps is None else float(eps),
            "basin_ratio": None if ratio is None else float(ratio),
            "basin_points": row_value(last, "basin_points"),
        }
        return StopReason(self.name, message, figures)
