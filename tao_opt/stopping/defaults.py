"""The stop rules a :class:`~tao_opt.TAOptimizer` uses when ``stop_rules`` is not given."""

from __future__ import annotations

from tao_opt.stopping.agreement import OneBasinTest
from tao_opt.stopping.base import StopRule
from tao_opt.stopping.boundary import BoundaryConvergence
from tao_opt.stopping.few_maxima import FewMaximaConvergence
from tao_opt.stopping.resolution import ResolutionConvergence
from tao_opt.stopping.rules import FailureStreak, MaxGenerations, Stagnation
from tao_opt.stopping.topology import TopologyConvergence

__all__ = ["default_stop_rules"]


def default_stop_rules() -> list[StopRule]:
    """The GA's default stop rules (they end the GA phase; the pipeline then runs the recommended stage).

    - topology convergence (:class:`~tao_opt.stopping.topology.TopologyConvergence`
      with its defaults): over 2 generations one persistent interior maximum that is
      the best point, in one smooth basin (the basin test); hands over to the gradient ascent;
    - few-maxima convergence (:class:`~tao_opt.stopping.few_maxima.FewMaximaConvergence`):
      2 to 5 persistent interior maxima, the same count over 2 generations, the
      best value stalled; hands over to the multistart ascent;
    - boundary convergence (:class:`~tao_opt.stopping.boundary.BoundaryConvergence`):
      the verdict one-sided (ridgeline extrapolation or expand-bounds) over 2
      generations, the data rising significantly across the best point, the best value stalled;
    - (all three decide only with a noise level measured near the best point)
    - resolution convergence (:class:`~tao_opt.stopping.resolution.ResolutionConvergence`),
      noise-free runs only: over 2 generations the elite's mean within 10 N_L (the
      relative tolerance) of the best value, the best value stalled;
    - the test for one basin (:class:`~tao_opt.stopping.agreement.OneBasinTest`), noise-free runs with a
      budget only: at half the budget without a verdict, the pipeline runs quasi-Newton ascents from
      two distant elite points; they end at one point (the verdict), or the GA goes on;
    - stagnation: no improvement at all of the best value over 30 generations;
    - a failure streak: every evaluation of the last 2 generations failed (a broken evaluator);
    - a safety net of 1,000 generations.

    Compose your own list to change them, for example
    ``default_stop_rules() + [MaxEvaluations(500)]``.
    """
    return [
        TopologyConvergence(),
        FewMaximaConvergence(),
        BoundaryConvergence(),
        ResolutionConvergence(),
        OneBasinTest(),
        Stagnation(tol=0.0, generations=30),
        FailureStreak(2),
        MaxGenerations(1000),
    ]
