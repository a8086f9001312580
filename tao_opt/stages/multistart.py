"""Several gradient ascents, one per persistent maximum, interleaved and sharing the archive."""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from tao_opt.candidate import Candidate
from tao_opt.space import SearchSpace, as_space
from tao_opt.stages.base import Composite, Stage, check_noise_level, check_seed
from tao_opt.stages.gradient import GradientAscent, default_budget
from tao_opt.stopping.base import StopDecision, StopReason
from tao_opt.validation import check_flag, check_int

__all__ = ["MultistartGradientAscent"]

logger = logging.getLogger("tao_opt.stages.multistart")


class MultistartGradientAscent(Composite):
    """One :class:`~tao_opt.stages.gradient.GradientAscent` per start, interleaved.

    ``ask(n)`` deals candidates round-robin from the ascents that have some to
    hand out, so that a parallel evaluator keeps all of them moving; ``tell``
    routes each result to the ascent that asked it. All ascents read and write
    the same archive, so each one's regression also uses the others' points.
    Two ascents whose centers come closer than the larger of their stencil
    spacings have found the same maximum: the one with the lower fitted value
    stops (``"merged"``). The stage stops when every ascent has stopped.

    Args:
        starts: start points, user units, shape ``(K, N)`` (K >= 1; best first).
        archive, space, maximize, noise_level: as for :class:`GradientAscent`.
        seed: seed of the stage's generator; each ascent gets an independent
            child generator (``numpy.random.SeedSequence.spawn``).
        max_evaluations: the stage's total budget of told results, over all its
            ascents (default ``40 (N + 1)`` per start); ``ask`` never hands out more.
        ascent_budget: the most one ascent may use (default ``max_evaluations``).
        source: the archive ``source`` of the records (default the stage's name).
        **options: further :class:`GradientAscent` options.

    Raises:
        ValueError: no start, bad bounds, or an argument out of range.
    """

    name = "multistart-gradient-ascent"

    def __init__(
        self,
        starts: Any,
        *,
        archive: Any,
        space: SearchSpace,
        maximize: bool = True,
        noise_level: float | None = None,
        seed: int | None = None,
        max_evaluations: int | None = None,
        ascent_budget: int | None = None,
        source: str = "multistart-gradient-ascent",
        **options: Any,
    ) -> None:
        space = as_space(space)
        pts = space.check_points(starts, argument="starts", inside=True)
        if pts.shape[0] < 1:
            raise ValueError("starts must hold at least one point, got none")
        seed = check_seed(seed, generator=False)
        noise_level = check_noise_level(noise_level)
        children = np.random.SeedSequence(seed).spawn(pts.shape[0])
        total = default_budget(space.dim) * pts.shape[0] if max_evaluations is None else max_evaluations
        check_int("max_evaluations", total, minimum=1)
        per = int(total) if ascent_budget is None else ascent_budget
        check_int("ascent_budget", per, minimum=1)
        self.space = space
        self.maximize = check_flag("maximize", maximize)
        self.source = source
        self.max_evaluations = int(total)
        self.ascents = [
            GradientAscent(
                p,
                archive=archive,
                space=space,
                maximize=maximize,
                noise_level=noise_level,
                seed=np.random.default_rng(s),
                max_evaluations=int(per),
                source=source,
                **options,
            )
            for p, s in zip(pts, children)
        ]
        self._merged: dict[int, StopReason] = {}
        self._turn = 0

    def _parts(self) -> list[Stage]:
        return list(self.ascents)

    @property
    def n_evaluations(self) -> int:
        """Results told to all ascents."""
        return sum(a.n_evaluations for a in self.ascents)

    def _active(self) -> list[int]:
        return [i for i, a in enumerate(self.ascents) if not a.stopped and i not in self._merged]

    def _merge_check(self) -> None:
        active = self._active()
        for a_pos, i in enumerate(active):
            for j in active[a_pos + 1 :]:
                if i in self._merged or j in self._merged:
                    continue
                ai, aj = self.ascents[i], self.ascents[j]
                if ai.center_value is None or aj.center_value is None:
                    continue
                if np.linalg.norm(ai.center - aj.center) < max(ai.h, aj.h):
                    lose = i if ai.center_value < aj.center_value else j
                    win = j if lose == i else i
                    if self.ascents[lose].pending:
                        continue  # wait for its outstanding results
                    self._merged[lose] = StopReason(
                        "merged", f"ascent {lose} reached the maximum of ascent {win}", {"ascent": lose, "into": win}
                    )
                    self.ascents[lose]._finish(
                        "merged", f"ascent {lose} reached the maximum of ascent {win}", {"into": win}
                    )
                    logger.info("multistart: ascent %d merged into ascent %d", lose, win)

    def _room(self) -> int:
        return self.max_evaluations - self.n_evaluations - len(self.pending)

    def ask(self, n: int | None = None) -> list[Candidate]:
        """Up to ``n`` candidates (all available when None, never past the total budget), dealt round-robin."""
        check_int("n", n, minimum=1, allow_none=True)
        self._merge_check()
        room = self._room()
        if room <= 0:
            return []
        n = room if n is None else min(int(n), room)
        out: list[Candidate] = []
        k = len(self.ascents)
        idle = 0
        while (n is None or len(out) < n) and idle < k:
            i = self._turn % k
            self._turn += 1
            got = self.ascents[i].ask(1) if i in self._active() else []
            if got:
                out.extend(got)
                idle = 0
            else:
                idle += 1
        return out

    def stop(self) -> StopDecision:
        """Falsy while some ascent goes on and the total budget lasts; then one reason per ascent."""
        self._merge_check()
        decisions = [a.stop() for a in self.ascents]
        if not all(decisions):
            if self.n_evaluations >= self.max_evaluations and not self.pending:
                return StopDecision(
                    (
                        StopReason(
                            "max-evaluations",
                            f"multistart: {self.n_evaluations} evaluations reached the stage's total budget "
                            f"of {self.max_evaluations}",
                            {"n_evaluations": self.n_evaluations, "max_evaluations": self.max_evaluations},
                        ),
                    )
                )
            return StopDecision(())
        reasons = []
        for i, d in enumerate(decisions):
            for r in d.reasons:
                reasons.append(StopReason(r.rule, f"ascent {i}: {r.message}", {"ascent": i, **r.figures}))
        return StopDecision(tuple(reasons))

    @property
    def centers(self) -> list[np.ndarray]:
        """Each ascent's current center, user units."""
        return [self.space.denormalize(a.center) for a in self.ascents]

    def __repr__(self) -> str:
        return f"MultistartGradientAscent({len(self.ascents)} ascents, {self.n_evaluations} evaluations)"
