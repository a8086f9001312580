"""Follow-up stages that carry out a recommendation (gradient ascent, multistart, ridgeline extrapolation),
the quasi-Newton ascent that polishes a noise-free run, and the noise-free test for one basin (two of them).

Each stage is an ask/tell optimiser with the interface of ``TAOptimizer``
(``ask(n=None)``, ``tell(candidate_or_id, value)`` / ``tell(candidates, values)``,
``tell_failure``, ``stop()``, ``best``), seeded with the run's archive and
writing its evaluations into it (records with ``source`` = the stage's name).
:func:`make_stage` builds the one an :class:`~tao_opt.decisions.Advice` names.
"""

from tao_opt.stages.agreement import QuasiNewtonAgreement
from tao_opt.stages.factory import make_stage
from tao_opt.stages.gradient import GradientAscent
from tao_opt.stages.multistart import MultistartGradientAscent
from tao_opt.stages.quasi_newton import QuasiNewton
from tao_opt.stages.ridgeline import RidgelineExtrapolation

__all__ = [
    "make_stage",
    "GradientAscent",
    "MultistartGradientAscent",
    "QuasiNewton",
    "QuasiNewtonAgreement",
    "RidgelineExtrapolation",
]
