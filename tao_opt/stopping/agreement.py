"""The noise-free test for one basin is due: end the GA phase so that the pipeline runs it (design record 0041).

On a deterministic objective (exact repeats, or the user's ``noise_level=0``) whose basin is not a quadratic,
no verdict of the data comes: the basin fit misses and the graph of a sparse sample counts spurious maxima
along a curved floor (0032). Exact values allow another test: quasi-Newton ascents from two distant points of
the elite that end at one point (:class:`~tao_opt.stages.agreement.QuasiNewtonAgreement`). This rule says when:
once the run has spent ``share`` of its budget. The pipeline runs the test once. When the test cannot run
(follow-up off, an elite too packed to show a second basin, too little budget left) or hands back (ends apart,
an ascent that hands back or takes no step), the GA goes on, and the pipeline ignores this rule's later
reasons (it is still checked each generation). The rule alone never ends a run.
"""

from __future__ import annotations

import math

from tao_opt.stopping.base import RunView, StopReason, StopRule
from tao_opt.stopping.rows import row_value
from tao_opt.validation import check_number

__all__ = ["OneBasinTest"]


class OneBasinTest(StopRule):
    """Say stop when a noise-free run with a budget has spent ``share`` of it (the pipeline then tests for one basin).

    A row qualifies when it is deterministic (``deterministic`` true) with a noise level N_L > 0 (the relative
    tolerance). The budget is the run's ``max_evaluations`` (:class:`~tao_opt.TAOptimizer`'s); a run view
    without one (a user's ``MaxEvaluations`` rule alone, a stopper for another optimizer) never qualifies.

    Args:
        share: the fraction of the budget spent before the test (a number in (0, 1), default 0.5: the other
            verdicts have had half the budget to come, and the GA half of it to explore).

    Raises:
        ValueError: ``share`` out of range (the message names it).
    """

    name = "agreement-test"

    def __init__(self, *, share: float = 0.5) -> None:
        self.share = check_number("share", share, minimum=0, maximum=1, strict=True)

    def check(self, run: RunView) -> StopReason | None:
        """A reason when the last row is noise-free and ``share`` of the run's budget is spent, else None."""
        budget = getattr(run, "max_evaluations", None)
        rows = list(run.history)
        if budget is None or not rows or not row_value(rows[-1], "deterministic", False):
            return None
        noise = row_value(rows[-1], "noise_level")
        if noise is None or not (math.isfinite(float(noise)) and float(noise) > 0):
            return None
        spent = int(run.n_evaluations)
        if spent < self.share * int(budget):
            return None
        return StopReason(
            self.name,
            (
                f"noise-free data, {spent} evaluations ({spent / int(budget):.2g} of the budget of {int(budget)}) "
                "without a verdict: quasi-Newton ascents from two distant elite points test for one basin"
            ),
            {"n_evaluations": spent, "max_evaluations": int(budget), "share": self.share, "noise_level": float(noise)},
        )
