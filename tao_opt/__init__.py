"""tao-opt: Topologically Assisted Optimization of expensive, noisy black-box objectives.

A DEAP-based ask/tell genetic algorithm whose archive of evaluations is analysed
topologically as the run goes (maxima from data alone, noise level, anti-noise
persistence, where the optimum lies); the diagnostics stop the run and
recommend, and carry out, the next method.

Public names are imported lazily, so that ``import tao_opt`` stays cheap.
"""

from __future__ import annotations

import importlib
import logging
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

logging.getLogger("tao_opt").addHandler(logging.NullHandler())

_LAZY = {
    "SearchSpace": "tao_opt.space",
    "EvalResult": "tao_opt.evaluation",
    "Archive": "tao_opt.archive",
    "Record": "tao_opt.archive",
    "TAOptimizer": "tao_opt.ga.optimizer",
    "Candidate": "tao_opt.candidate",
    "BestPoint": "tao_opt.candidate",
    "maximize": "tao_opt.loop",
    "minimize": "tao_opt.loop",
    "OptimizeResult": "tao_opt.loop",
    "analyze": "tao_opt.analysis",
    "TopologyReport": "tao_opt.report",
    "Maximum": "tao_opt.report",
    "Recommendation": "tao_opt.decisions",
    "Advice": "tao_opt.decisions",
    "StopDecision": "tao_opt.stopping",
    "StopReason": "tao_opt.stopping",
    "StopRule": "tao_opt.stopping",
    "Phase": "tao_opt.pipeline",
    "ExpandBounds": "tao_opt.pipeline",
}

__all__ = ["__version__", *_LAZY]

if TYPE_CHECKING:  # pragma: no cover
    from tao_opt.analysis import analyze
    from tao_opt.archive import Archive, Record
    from tao_opt.candidate import BestPoint, Candidate
    from tao_opt.decisions import Advice, Recommendation
    from tao_opt.evaluation import EvalResult
    from tao_opt.ga.optimizer import TAOptimizer
    from tao_opt.loop import OptimizeResult, maximize, minimize
    from tao_opt.pipeline import ExpandBounds, Phase
    from tao_opt.report import Maximum, TopologyReport
    from tao_opt.space import SearchSpace
    from tao_opt.stopping import StopDecision, StopReason, StopRule


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'tao_opt' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
