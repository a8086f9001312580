"""Stop rules: small composable objects answering one question, "should the run stop?"."""

from tao_opt.stopping.base import RunView, StopDecision, StopReason, StopRule
from tao_opt.stopping.rules import MaxEvaluations, MaxGenerations, Stagnation, TargetValue

__all__ = [
    "RunView",
    "StopDecision",
    "StopReason",
    "StopRule",
    "MaxEvaluations",
    "MaxGenerations",
    "Stagnation",
    "TargetValue",
]
