"""Stop rules: small composable objects answering one question, "should the run stop?"."""

from tao_opt.stopping.base import RunView, StopDecision, StopReason, StopRule
from tao_opt.stopping.rules import MaxEvaluations, MaxGenerations, Stagnation, TargetValue

__all__ = [
    "TopologyConvergence",
    "default_stop_rules",
    "RunView",
    "StopDecision",
    "StopReason",
    "StopRule",
    "MaxEvaluations",
    "MaxGenerations",
    "Stagnation",
    "TargetValue",
]


def __getattr__(name: str):  # the topology rule and the default list, imported on first use
    if name == "TopologyConvergence":
        from tao_opt.stopping.topology import TopologyConvergence

        return TopologyConvergence
    if name == "default_stop_rules":
        from tao_opt.ga.optimizer import default_stop_rules

        return default_stop_rules
    raise AttributeError(f"module 'tao_opt.stopping' has no attribute {name!r}")
