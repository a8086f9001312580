"""Stop rules: small composable objects answering one question, "should the run stop?"."""

from tao_opt.stopping.agreement import OneBasinTest
from tao_opt.stopping.base import RunView, StopDecision, StopReason, StopRule
from tao_opt.stopping.boundary import BoundaryConvergence
from tao_opt.stopping.defaults import default_stop_rules
from tao_opt.stopping.few_maxima import FewMaximaConvergence
from tao_opt.stopping.resolution import ResolutionConvergence
from tao_opt.stopping.rules import FailureStreak, MaxEvaluations, MaxGenerations, Stagnation, TargetValue
from tao_opt.stopping.topology import TopologyConvergence

__all__ = [
    "TopologyConvergence",
    "FewMaximaConvergence",
    "BoundaryConvergence",
    "ResolutionConvergence",
    "OneBasinTest",
    "default_stop_rules",
    "RunView",
    "StopDecision",
    "StopReason",
    "StopRule",
    "FailureStreak",
    "MaxEvaluations",
    "MaxGenerations",
    "Stagnation",
    "TargetValue",
]
