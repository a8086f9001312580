"""Quasi-Newton ascents from two distant points of the elite: one basin when they reach the same value.

On a noise-free objective whose basin is not a quadratic (a curved valley, a flat or pointed bottom) the
data's own tests cannot call one maximum: the basin fit misses, and the neighbourhood graph of a sparse
sample counts spurious maxima along a valley's floor (design record 0032). Exact values allow a test the
noise forbids: a converged local ascent ends at a maximum to the tolerance of the values, so two ascents
from far-apart points of the elite that end at the same point (values within :data:`AGREE_TOLERANCES`
noise-free N_L, points within :data:`AGREE_DISTANCE` of the box's diagonal) climbed one maximum; two that end
apart show the elite spans two basins (design record 0041). Each ascent starts with a short step
(:data:`FIRST_STEP`), so that it climbs its own start's basin rather than jump to another one.

The ascents (:class:`~tao_opt.stages.quasi_newton.QuasiNewton`, ``hand_back=True``) run one after the
other, each with an equal share of what the earlier ones left of the stage's budget; the second starts when
the first has stopped, and reads the archive as it then is. The stage stops with

- ``"local-searches-agree"`` when every ascent converged and they end at one point (values within the
  tolerance, ends within :data:`AGREE_DISTANCE`): the verdict;
- ``"hand-back"`` when an ascent hands back (a rough objective, a climb its budget does not finish) or
  takes no step at all (every stencil point worse than its start: a rough objective's spike), when
  the ascents end apart (several maxima), or when the better one ends on the box's face (a boundary optimum,
  which the boundary verdicts handle): the GA goes on, the ascents' points in the archive. An ascent that
  does not hand back counts as converged: its last step gained at most the tolerance.

Its ``best`` is the best of the ascents' current centers, never worse than the best start.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from tao_opt.candidate import Candidate
from tao_opt.decisions import WALL_TOLERANCE
from tao_opt.space import SearchSpace, as_space
from tao_opt.stages.base import Composite, Stage, check_noise_level
from tao_opt.stages.gradient import HAND_BACK
from tao_opt.stages.quasi_newton import QuasiNewton
from tao_opt.stopping.base import StopDecision, StopReason
from tao_opt.validation import check_flag, check_int

__all__ = ["QuasiNewtonAgreement", "AGREE_RULE", "AGREE_TOLERANCES", "AGREE_DISTANCE", "FIRST_STEP"]

logger = logging.getLogger("tao_opt.stages.agreement")

#: The verdict's rule name.
AGREE_RULE = "local-searches-agree"
#: Converged values within this many tolerances (noise-free N_L, 1e-9 of the values' scale) are one maximum:
#: the spread the resolution rule allows an elite (0017).
AGREE_TOLERANCES = 10.0
#: ... and ends within this fraction of the box's diagonal of each other: two maxima of equal height (a
#: symmetric landscape's) are not one.
AGREE_DISTANCE = 1e-3
#: Each ascent's first step (normalised units): short, so that it climbs the basin its start lies in before
#: BFGS lengthens its steps; a first step of the data's spacing jumps between the cells of a rugged landscape.
FIRST_STEP = 1e-3


class QuasiNewtonAgreement(Composite):
    """Quasi-Newton ascents from each start in turn; their ends agree, or the run goes back to the GA.

    Args:
        starts: start points, user units, shape ``(K, N)`` with K >= 2 (the best point first).
        archive: the run's archive (data source and sink).
        space: the search space.
        maximize: the sense of the objective.
        noise_level: the tolerance on the value (objective units, >= 0; None: 0): a noise-free run's N_L.
        max_evaluations: the stage's budget of told results (at least ``K (N + 5)``: one gradient and one line
            search each); each ascent has an equal share of what the earlier ones left.
        seed: accepted for the interface of the other stages; the method draws no random numbers.
        source: archive ``source`` of the stage's records.

    Raises:
        ValueError: fewer than two starts, a start outside the box, a budget below ``K (N + 5)``, a bad
            ``noise_level`` (each message names the argument).
    """

    name = "quasi-newton-agreement"

    def __init__(
        self,
        starts: Any,
        *,
        archive: Any,
        space: SearchSpace,
        maximize: bool = True,
        noise_level: float | None = None,
        max_evaluations: int,
        seed: Any = None,
        source: str = "quasi-newton-agreement",
    ) -> None:
        space = as_space(space)
        pts = space.check_points(starts, argument="starts", inside=True)
        if pts.shape[0] < 2:
            raise ValueError(f"starts must hold at least two points, got {pts.shape[0]}")
        floor = pts.shape[0] * (space.dim + 5)
        check_int("max_evaluations", max_evaluations, minimum=floor)
        self.tolerance = check_noise_level(noise_level)
        self.space = space
        self.maximize = check_flag("maximize", maximize)
        self.source = source
        self.max_evaluations = int(max_evaluations)
        self.starts = pts
        self._archive = archive
        self.searches: list[QuasiNewton] = []
        self._reasons: list[StopReason] = []
        self._next()

    # ------------------------------------------------------------------ the sequence

    @property
    def archive(self) -> Any:
        return self._archive

    @archive.setter
    def archive(self, archive: Any) -> None:  # a resumed stage is rebound to the live archive
        self._archive = archive
        for search in self.searches:
            search.archive = archive

    def _next(self) -> None:
        k = len(self.searches)
        # an equal share of what the earlier ascents left: a start far down a valley gets what a near one saved
        per = (self.max_evaluations - self.n_evaluations) // (len(self.starts) - k)
        self.searches.append(
            QuasiNewton(
                self.starts[k],
                archive=self._archive,
                space=self.space,
                maximize=self.maximize,
                noise_level=self.tolerance,
                max_evaluations=per,
                hand_back=True,
                step=max(FIRST_STEP, 10.0 * float(self._archive.duplicate_tol)),
                source=self.source,
            )
        )

    def _advance(self) -> None:
        """Start the next ascent when the current one is over, or decide (bounded: one pass per start)."""
        for _ in range(len(self.starts) + 1):
            if self._reasons:
                return
            current = self.searches[-1]
            decision = current.stop()
            if not decision or current.pending:
                return
            k = len(self.searches) - 1
            handed = [r for r in decision.reasons if r.rule == HAND_BACK]
            if handed:
                self._finish(
                    HAND_BACK,
                    f"quasi-newton-agreement: ascent {k} handed back ({handed[0].message})",
                    {"ascent": k, **handed[0].figures},
                )
                return
            if current.n_accepted == 0:
                # every stencil point worse than the start, and no step taken: on exact values a spike of a rough
                # objective (a converged solver's numerical noise) looks so, and the ascents would test nothing
                self._finish(
                    HAND_BACK,
                    f"quasi-newton-agreement: ascent {k} took no step (every stencil point is worse than its start: "
                    "an optimum at the stencil's scale, as a rough objective's spikes are): no test",
                    {"ascent": k, **decision.reasons[0].figures},
                )
                return
            if len(self.searches) < len(self.starts):
                self._next()
                continue
            self._decide()

    def _decide(self) -> None:
        sign = 1.0 if self.maximize else -1.0
        ends = [s.best for s in self.searches]
        if any(b is None for b in ends):  # a start whose evaluation failed: no test
            self._finish(HAND_BACK, "quasi-newton-agreement: an ascent has no evaluated point", {})
            return
        values = [float(b.value) for b in ends if b is not None]
        signed = [sign * v for v in values]
        spread = max(signed) - min(signed)
        allowed = AGREE_TOLERANCES * self.tolerance
        U = self.space.normalize(np.array([b.x for b in ends if b is not None]))
        S = self.space.normalize(self.starts)
        diagonal = math.sqrt(self.space.dim)
        end_distance = float(np.linalg.norm(U[1:] - U[0], axis=1).max()) / diagonal
        figures: dict[str, Any] = {
            "values": values,
            "spread": spread,
            "allowed": allowed,
            "noise_level": self.tolerance,
            "start_distance": float(np.linalg.norm(S[1:] - S[0], axis=1).max()) / diagonal,
            "end_distance": end_distance,
            "n_evaluations": self.n_evaluations,
        }
        top = int(np.argmax(signed))
        on_face = bool(np.any((U[top] <= WALL_TOLERANCE) | (U[top] >= 1.0 - WALL_TOLERANCE)))
        if on_face:
            # an optimum the box cuts off is the boundary verdicts' (ridgeline, expand-bounds), not one interior basin
            self._finish(
                HAND_BACK,
                "quasi-newton-agreement: hands the run back to the GA: the better ascent ended on the box's face "
                "(the optimum may lie beyond it)",
                {**figures, "on_face": True},
            )
            return
        if spread <= allowed and end_distance <= AGREE_DISTANCE:
            self._finish(
                AGREE_RULE,
                f"{len(ends)} quasi-Newton ascents from elite points {figures['start_distance']:.3g} of the box's "
                f"diagonal apart converged to one value (spread {spread:.3g} <= {AGREE_TOLERANCES:g} N_L = "
                f"{allowed:.3g}, ends {end_distance:.3g} of the diagonal apart): one maximum",
                figures,
            )
        else:
            self._finish(
                HAND_BACK,
                f"quasi-newton-agreement: hands the run back to the GA: the ascents converged to values "
                f"{spread:.3g} apart (at most {AGREE_TOLERANCES:g} N_L = {allowed:.3g} is one maximum) and points "
                f"{end_distance:.3g} of the box's diagonal apart (at most {AGREE_DISTANCE:g}): the elite "
                "spans several maxima",
                {**figures, "ends_apart": True},
            )

    def _finish(self, rule: str, message: str, figures: dict[str, Any]) -> None:
        logger.info("%s stops: %s", self.name, message)
        self._reasons.append(StopReason(rule, message, figures))

    # ------------------------------------------------------------------ ask / tell

    def _parts(self) -> list[Stage]:
        return list(self.searches)

    @property
    def n_evaluations(self) -> int:
        """Results told to all ascents."""
        return sum(s.n_evaluations for s in self.searches)

    @property
    def step(self) -> int:
        return sum(s.step for s in self.searches)

    @property
    def stopped(self) -> bool:
        """True once the stage has said stop."""
        self._advance()
        return bool(self._reasons)

    def ask(self, n: int | None = None) -> list[Candidate]:
        """Up to ``n`` candidates of the current ascent ([] while it waits for results, or once stopped).

        Raises:
            ValueError: ``n`` is not an integer >= 1 or None.
        """
        check_int("n", n, minimum=1, allow_none=True)
        self._advance()
        if self._reasons:
            return []
        return self.searches[-1].ask(n)

    def stop(self) -> StopDecision:
        """Falsy while an ascent goes on; then the verdict or the hand-back, with figures."""
        self._advance()
        return StopDecision(tuple(self._reasons))

    def __repr__(self) -> str:
        return (
            f"QuasiNewtonAgreement({len(self.searches)}/{len(self.starts)} ascents, "
            f"{self.n_evaluations}/{self.max_evaluations} evaluations)"
        )
