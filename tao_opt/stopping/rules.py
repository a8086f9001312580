"""Budget and progress stop rules."""

from __future__ import annotations

from tao_opt.stopping.base import RunView, StopReason, StopRule
from tao_opt.validation import check_int, check_number

__all__ = ["MaxEvaluations", "MaxGenerations", "TargetValue", "Stagnation", "FailureStreak"]


class MaxEvaluations(StopRule):
    """Stop once ``n`` evaluations have been told.

    Counted are the results (successful or failed: a failed CFD run costs as
    much as one that converged) of candidates this run asked; prior data told
    without being asked does not count against the budget.
    """

    name = "max-evaluations"

    def __init__(self, n: int) -> None:
        self.n = check_int("n", n, minimum=1)

    def check(self, run: RunView) -> StopReason | None:
        """A :class:`StopReason` with the figures when the rule says stop, else None."""
        if run.n_evaluations >= self.n:
            return StopReason(
                self.name,
                f"{run.n_evaluations} evaluations reached the budget of {self.n}",
                {"n_evaluations": run.n_evaluations, "max_evaluations": self.n},
            )
        return None


class MaxGenerations(StopRule):
    """Stop once ``n`` generations have been completed."""

    name = "max-generations"

    def __init__(self, n: int) -> None:
        self.n = check_int("n", n, minimum=1)

    def check(self, run: RunView) -> StopReason | None:
        """A :class:`StopReason` with the figures when the rule says stop, else None."""
        if run.generation >= self.n:
            return StopReason(
                self.name,
                f"{run.generation} generations completed (limit {self.n})",
                {"generations": run.generation, "max_generations": self.n},
            )
        return None


class TargetValue(StopRule):
    """Stop once the best value reaches ``target`` (>= when maximising, <= when minimising)."""

    name = "target-value"

    def __init__(self, target: float) -> None:
        self.target = check_number("target", target)

    def check(self, run: RunView) -> StopReason | None:
        """A :class:`StopReason` with the figures when the rule says stop, else None."""
        if not run.best_values:
            return None
        best = run.best_values[-1]
        reached = best >= self.target if run.maximize else best <= self.target
        if reached:
            return StopReason(
                self.name,
                f"best value {best:.6g} reached the target {self.target:.6g}",
                {"best": best, "target": self.target},
            )
        return None


class Stagnation(StopRule):
    """Stop when the best value improved by at most ``tol`` over the last ``generations`` generations.

    Args:
        tol: smallest improvement that counts, in objective units (>= 0).
        generations: the window k, in completed generations (default 10).
    """

    name = "stagnation"

    def __init__(self, tol: float = 0.0, generations: int = 10) -> None:
        self.tol = check_number("tol", tol, minimum=0)
        self.generations = check_int("generations", generations, minimum=1)

    def check(self, run: RunView) -> StopReason | None:
        """A :class:`StopReason` with the figures when the rule says stop, else None."""
        values = run.best_values
        if len(values) <= self.generations:
            return None
        then, now = values[-1 - self.generations], values[-1]
        improvement = (now - then) if run.maximize else (then - now)
        if improvement <= self.tol:
            return StopReason(
                self.name,
                f"best value improved by {improvement:.3g} over the last {self.generations} generations (tolerance {self.tol:.3g})",
                {"improvement": improvement, "tol": self.tol, "generations": self.generations},
            )
        return None


class FailureStreak(StopRule):
    """Stop when every evaluation of the last ``generations`` generations failed.

    Read from the history rows: over the window, the failed records ``n_failed`` grew by as
    much as the results told ``n_evaluations`` (failures included). A broken evaluator
    (a crashed solver, an expired licence) would otherwise spend the whole budget on
    failures; the run ends with the best answer so far, and a resume goes on once it is mended.

    Args:
        generations: the window k, in completed generations (default 2).

    Raises:
        ValueError: ``generations`` is not an integer >= 1.
    """

    name = "evaluations-failing"

    def __init__(self, generations: int = 2) -> None:
        self.generations = check_int("generations", generations, minimum=1)

    def check(self, run: RunView) -> StopReason | None:
        """A reason when every result told over the last ``generations`` rows failed, else None."""
        rows = list(run.history)
        k = self.generations
        if len(rows) < k + 1:
            return None
        first, last = rows[-1 - k], rows[-1]
        try:
            told = int(last["n_evaluations"]) - int(first["n_evaluations"])
            failed = int(last["n_failed"]) - int(first["n_failed"])
        except (KeyError, TypeError, ValueError):
            return None  # rows without n_failed (an older archive): no verdict
        if told <= 0 or failed < told:
            return None
        return StopReason(
            self.name,
            f"all {told} evaluations of the last {k} generations failed (see the archive's failure reasons): "
            "the evaluator seems broken; the run ends with the best answer so far",
            {"generations": k, "failed": told},
        )
