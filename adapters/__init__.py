"""Adapters: evaluators, executors, the DEAP bridge and stoppers for other optimizers (installed as ``tao_opt.adapters``).

Evaluation (every evaluator returns :class:`tao_opt.EvalResult`):

* :class:`FunctionEvaluator` (a Python callable, one point at a time),
  :class:`VectorizedEvaluator` (a batch of points in one call),
  :class:`SubprocessEvaluator` (an external solver, one process per candidate).

Running (any ask/tell optimizer, any ``concurrent.futures.Executor``):

* :func:`run` (generational or asynchronous), :class:`RunStats`, :class:`RunEvent`;
* :class:`DaskExecutor` for a ``dask.distributed.Client`` (the ``dask`` extra).

DEAP: :func:`analyze_population`, :func:`population_arrays`, :func:`toolbox_operators`.

Stopping other optimizers: :class:`TopologyStopper`, with the hooks
:class:`PycmaCallback`, :class:`OptunaCallback` and :class:`PymooTermination`.

Names are imported lazily: ``import tao_opt.adapters`` imports neither dask nor the
analysis.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_LAZY = {
    "Evaluator": "tao_opt.adapters.evaluators",
    "BaseEvaluator": "tao_opt.adapters.evaluators",
    "FunctionEvaluator": "tao_opt.adapters.evaluators",
    "VectorizedEvaluator": "tao_opt.adapters.evaluators",
    "as_evaluator": "tao_opt.adapters.evaluators",
    "SubprocessEvaluator": "tao_opt.adapters.external",
    "parse_float": "tao_opt.adapters.external",
    "run": "tao_opt.adapters.runner",
    "RunStats": "tao_opt.adapters.runner",
    "RunEvent": "tao_opt.adapters.runner",
    "evaluate_task": "tao_opt.adapters.executors",
    "DaskExecutor": "tao_opt.adapters.dask",
    "analyze_population": "tao_opt.adapters.deap_bridge",
    "population_arrays": "tao_opt.adapters.deap_bridge",
    "toolbox_operators": "tao_opt.adapters.deap_bridge",
    "TopologyStopper": "tao_opt.adapters.stoppers",
    "PycmaCallback": "tao_opt.adapters.stoppers",
    "OptunaCallback": "tao_opt.adapters.stoppers",
    "PymooTermination": "tao_opt.adapters.stoppers",
}

__all__ = sorted(_LAZY)

if TYPE_CHECKING:  # pragma: no cover
    from tao_opt.adapters.dask import DaskExecutor
    from tao_opt.adapters.deap_bridge import analyze_population, population_arrays, toolbox_operators
    from tao_opt.adapters.evaluators import (
        BaseEvaluator,
        Evaluator,
        FunctionEvaluator,
        VectorizedEvaluator,
        as_evaluator,
    )
    from tao_opt.adapters.executors import evaluate_task
    from tao_opt.adapters.external import SubprocessEvaluator, parse_float
    from tao_opt.adapters.runner import RunEvent, RunStats, run
    from tao_opt.adapters.stoppers import OptunaCallback, PycmaCallback, PymooTermination, TopologyStopper


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'tao_opt.adapters' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
