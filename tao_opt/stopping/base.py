"""The stop-rule protocol and the decision object ``stop()`` returns."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, Iterable, Iterator, Mapping, Protocol, Sequence

from tao_opt.space import SearchSpace

__all__ = ["RunView", "StopReason", "StopDecision", "StopRule", "check_rules"]


class RunView(Protocol):
    """What a stop rule may read of a run (``TAOptimizer`` and the stoppers for
    other optimizers provide it)."""

    @property
    def maximize(self) -> bool:
        """True when the run maximises."""

    @property
    def n_evaluations(self) -> int:
        """Results told so far."""

    @property
    def generation(self) -> int:
        """Completed generations."""

    @property
    def space(self) -> SearchSpace | None:
        """The search box, when known."""

    @property
    def best_values(self) -> Sequence[float]:
        """Best-so-far value after each completed generation (user's sign)."""

    @property
    def history(self) -> Sequence[Mapping[str, Any]]:
        """One diagnostics row per completed generation."""


@dataclass(frozen=True)
class StopReason:
    """Why a rule says stop.

    Attributes:
        rule: the rule's name (for example ``"max-evaluations"``).
        message: a sentence for a person, with the figures in it.
        figures: the same figures by name (JSON-serialisable).
    """

    rule: str
    message: str
    figures: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form: rule, message, figures."""
        return {"rule": self.rule, "message": self.message, "figures": dict(self.figures)}


@dataclass(frozen=True)
class StopDecision:
    """Falsy while the run should go on; truthy, with each reason, when it should stop.

    Like pycma's ``es.stop()``: ``if opt.stop(): print(opt.stop().reasons)``.
    """

    reasons: tuple[StopReason, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.reasons)

    def __iter__(self) -> Iterator[StopReason]:
        return iter(self.reasons)

    def __len__(self) -> int:
        return len(self.reasons)

    @property
    def rules(self) -> list[str]:
        """Names of the rules that said stop."""
        return [r.rule for r in self.reasons]

    def __str__(self) -> str:
        if not self.reasons:
            return "continue"
        return "; ".join(f"{r.rule}: {r.message}" for r in self.reasons)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form: ``stop`` (bool) and the reasons."""
        return {"stop": bool(self), "reasons": [r.to_dict() for r in self.reasons]}


class StopRule(ABC):
    """A rule that answers one question: should this run stop now?

    Subclasses set ``name`` and implement :meth:`check`. Rules must not change
    the run; a rule may keep its own small state (for example a counter of
    consecutive generations) but must be able to rebuild it from ``run.history``
    and ``run.best_values``, so that a resumed run decides as the original would.
    """

    name: str = "rule"

    @abstractmethod
    def check(self, run: RunView) -> StopReason | None:
        """Return a :class:`StopReason` when the run should stop, else None."""

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in vars(self).items() if not k.startswith("_"))
        return f"{type(self).__name__}({params})"


def check_rules(rules: Iterable[StopRule], run: RunView) -> StopDecision:
    """Ask every rule; the decision holds the reasons of those that say stop."""
    reasons = [reason for rule in rules if (reason := rule.check(run)) is not None]
    return StopDecision(tuple(reasons))
