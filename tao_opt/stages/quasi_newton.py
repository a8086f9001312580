"""A quasi-Newton ascent for noise-free objectives: forward-difference gradients, BFGS, a three-point line search.

On exact values a GA closes in on an optimum slowly (its last digits come from chance), and the noisy
:class:`~tao_opt.stages.gradient.GradientAscent` cannot resolve them either: its stencil is sized to
beat a noise there is none of. This stage finishes such a run the way a local method for smooth
deterministic objectives does (the role pycma's own local convergence plays). Normalised coordinates,
values signed so that larger is better:

1. **Gradient.** At the center c, the ``N`` points ``c + s_i h e_i`` (``h`` = :data:`FD_STEP` of the
   box's width, ``s_i = -1`` where ``c_i + h`` is beyond the face) give the forward-difference gradient
   g. The start's value is its evaluation in the archive (evaluated first when the archive has none).
2. **Direction.** ``d = H g`` with H the BFGS approximation of the inverse of minus the Hessian,
   updated from the last accepted step ``s`` and gradient change ``y = g_old - g`` when ``s . y > 0``;
   before the first update (or when ``d`` is not an ascent direction) ``H`` is the identity scaled so
   that the step's length is the data's spacing around the start. Components that leave the box at
   a face c lies on are dropped (a projected step).
3. **Line search.** One batch of three trial points, ``c + d``, ``c + d / 4`` and ``c + 4 d`` (clipped to
   the box). The best is accepted when its value beats c's (exact values: any gain is real); otherwise
   the step is divided by :data:`SHRINK` (16) and tried again. The new batch's longest trial is then the
   failed batch's shortest, whose value the archive holds: it is read, not evaluated again.
4. **Stops.** Two accepted steps in a row that gain at most ``tolerance`` (the noise-free N_L, a
   relative tolerance on the value, like pycma's ``tolfun``): converged. A step below
   :data:`MIN_STEP` (at least 10 duplicate tolerances) with no gain: converged when some step was accepted before; when none was, the
   start is not in a smooth basin at the stencil's scale (a kink, a rough deterministic objective)
   and the stage **hands the run back** to the GA (unless every stencil point is worse than the start: an
   optimum at the stencil's scale). A zero gradient, likewise. A first step that gains less than
   :data:`ROUGH_RATIO` of what the gradient predicts over it hands back too (roughness at the stencil's
   scale: the differences are noise). A budget that runs out while the last step still gained more than
   the tolerance hands back (a long curved valley).

The result (``best``) is the current center, never worse than the start: only gains move it.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from tao_opt.candidate import BestPoint
from tao_opt.runcore import best_point_at, cleaned_row_at, cleaned_rows_at
from tao_opt.space import SearchSpace, as_space
from tao_opt.stages.base import Stage, check_noise_level, check_seed
from tao_opt.stages.gradient import HAND_BACK
from tao_opt.validation import check_flag, check_int, check_number

__all__ = ["QuasiNewton", "default_budget", "FD_STEP", "MIN_STEP"]

#: Forward-difference spacing, a fraction of the box's width (normalised units): the truncation error of a
#: smooth objective and the rounding of float64 values (1e-16 / FD_STEP) balance near here.
FD_STEP = 1e-7
#: The shortest trial step (normalised units) before a line search gives up, at least 10 times the archive's
#: duplicate tolerance: a trial closer to the center would be merged with it as a repeat that disagrees.
MIN_STEP = 1e-8
#: Trial fractions of the step in one line-search batch, and the factor a failed batch divides it by.
TRIALS = (1.0, 0.25, 4.0)
SHRINK = 16.0
#: Accepted steps in a row that gain at most the tolerance before the stage has converged.
PATIENCE = 2
#: The first accepted step must gain at least this fraction of what the gradient predicts over it (``g . s``):
#: on a smooth objective the best of the trials gains a good part of it (at least 0.2 of it on a quadratic,
#: unless only the shortest trial gains), where the objective is rough at the stencil's scale (a
#: deterministic solver's discretisation noise) the stencil's differences are the roughness's, and predict
#: thousands of times the gain.
ROUGH_RATIO = 1e-3

logger = logging.getLogger("tao_opt.stages.quasi_newton")


def default_budget(n_dims: int) -> int:
    """Default evaluation budget: ``25 (N + 1)`` (about 20 iterations of ``N + 2`` evaluations at N = 5)."""
    return 25 * (int(n_dims) + 1)


class QuasiNewton(Stage):
    """Ask/tell BFGS ascent with forward-difference gradients, for noise-free objectives (module docstring).

    Args:
        start: the start point, user units, shape ``(N,)`` (inside the box).
        archive: the run's archive (data source and sink).
        space: the search space.
        maximize: the sense of the objective (False: descent).
        noise_level: the tolerance on the value (objective units, >= 0; None: 0): steps that gain at most
            this much count as no progress. A noise-free run's N_L (``1e-9`` of the values' scale).
        seed: accepted for the interface of the other stages (None, an integer >= 0 or a numpy Generator);
            the method draws no random numbers.
        max_evaluations: budget of told results (default ``25 (N + 1)``).
        step: the first step's length, normalised units, in ``[min_step, sqrt(N)]`` (the box's diagonal;
            ``min_step`` is the larger of :data:`MIN_STEP` and 10 duplicate tolerances). Default: the median
            distance from the start to its ``2 (N + 1)`` nearest archive points, within ``[1e-6, 0.1]``.
        hand_back: a budget that runs out while the last step still gains beyond the tolerance hands the
            run back (default True); False stops with ``max-evaluations`` (a run's final polish, whose
            budget is all the run has left).
        source: archive ``source`` of the stage's records.

    An archive without a bound space gets ``space`` bound (:class:`~tao_opt.stages.base.Stage`). Points are
    checked against the archive when they are proposed: a point another writer evaluates between the
    proposal and the ask is evaluated again (a repeat).

    Raises:
        ValueError: an argument out of range (the message names it), a start outside the box.
    """

    name = "quasi-newton"

    def __init__(
        self,
        start: Any,
        *,
        archive: Any,
        space: SearchSpace,
        maximize: bool = True,
        noise_level: float | None = None,
        seed: Any = None,
        max_evaluations: int | None = None,
        step: float | None = None,
        hand_back: bool = True,
        source: str = "quasi-newton",
    ) -> None:
        space = as_space(space)
        budget = default_budget(space.dim) if max_evaluations is None else max_evaluations
        check_int("max_evaluations", budget, minimum=1)
        super().__init__(archive=archive, space=space, maximize=maximize, source=source, max_evaluations=budget)
        x0 = space.check_points(start, argument="start", inside=True)
        if x0.shape[0] != 1:
            raise ValueError(f"start must be one point, got {x0.shape[0]}")
        self.tolerance = check_noise_level(noise_level)
        check_seed(seed)
        # the stencil's spacing and the shortest step both lie beyond the archive's duplicate distance: a point
        # closer to the center would merge with it as a repeat
        self.fd_step = max(FD_STEP, 10.0 * float(archive.duplicate_tol))
        self.min_step = max(MIN_STEP, 10.0 * float(archive.duplicate_tol))
        self.hand_back = check_flag("hand_back", hand_back)
        self.center = space.normalize(x0[0])
        self.start = self.center.copy()
        if step is not None:
            self.first_step = check_number("step", step, minimum=self.min_step, maximum=math.sqrt(space.dim))
        else:
            self.first_step = self._spacing()
        self.value: float | None = None  # the center's value (signed)
        self.gradient: np.ndarray | None = None
        self.inverse: np.ndarray | None = None  # H, the BFGS inverse of minus the Hessian
        self._last_step: np.ndarray | None = None
        self._direction = np.zeros(space.dim)
        self._small = 0
        self._gain = math.inf
        self.n_accepted = 0
        self._optimal_at_start = False
        self._phase = "gradient"
        self._points: list[np.ndarray] = []
        self._known: list[float | None] = []
        self._all_known = False  # the batch just proposed is all in the archive: go on without asking
        # the start's value: its own evaluation when the archive holds it (a second one through the round trip
        # to normalised units may differ in its last bits, a repeat that disagrees); else evaluated first
        row = cleaned_row_at(archive, x0[0])
        if row is not None:
            self.value = self._sign * float(archive.cleaned().y[row])
        self._propose_gradient(with_center=self.value is None)
        self._go_on()

    # ------------------------------------------------------------------ pieces

    def _spacing(self) -> float:
        U, _ = self._data()
        n = self.space.dim
        if U.shape[0] < 2:
            return 0.05
        d = np.sort(np.sqrt(((U - self.center) ** 2).sum(axis=1)))
        near = d[d > 0][: 2 * (n + 1)]
        spacing = float(np.median(near)) if near.size else 0.05
        return float(min(max(spacing, 1e-6), 0.1))

    def _offsets(self) -> np.ndarray:
        """The stencil's signed spacings: backward where the forward point would leave the box."""
        h = self.fd_step
        return np.where(self.center + h > 1.0, -h, h)

    def _propose_gradient(self, *, with_center: bool = False) -> None:
        h = self._offsets()
        pts = [self.center.copy()] if with_center else []
        for i in range(self.space.dim):
            p = self.center.copy()
            p[i] += h[i]
            pts.append(p)
        self._with_center = with_center
        # a box a few floats wide: a stencil point the round trip to user units puts back on the center (or
        # far from c + h e_i) gives no difference to divide
        c = self.space.normalize(self.space.clip(self.space.denormalize(self.center)))
        for i in range(self.space.dim):
            back = self.space.normalize(self.space.clip(self.space.denormalize(pts[-self.space.dim + i])))
            if not abs((back[i] - c[i]) - h[i]) <= 0.5 * abs(h[i]):
                self._finish(
                    HAND_BACK,
                    "quasi-newton: hands the run back to the GA: the box is too narrow for a finite-difference "
                    f"stencil ({self.fd_step:g} of its width does not survive the rounding of user units)",
                    self._figures(),
                )
                return
        self._propose_points("gradient", pts)

    def _propose_points(self, phase: str, points: list[np.ndarray]) -> None:
        """Ask for ``points`` (normalised), in this order; a point the archive already holds within its duplicate
        tolerance is not evaluated again: its value is known (a second evaluation through other rounding is a
        repeat that may disagree in its last digits, and would mark the objective noisy)."""
        self._phase = phase
        self._points = [np.clip(np.asarray(p, dtype=float), 0.0, 1.0) for p in points]
        merged = self.archive.cleaned()
        rows = cleaned_rows_at(self.archive, self.space.denormalize(np.array(self._points)))
        self._known = [None if row is None else self._sign * float(merged.y[row]) for row in rows]
        new = [p for p, row in zip(self._points, rows) if row is None]
        if new:
            self._propose(new)
        else:  # every point known: go on at once, in _go_on's loop (a resumed run replays many such batches)
            self._all_known = True

    def _projected(self, d: np.ndarray) -> np.ndarray:
        """``d`` without the components that leave the box at a face the center lies on."""
        out = d.copy()
        out[(self.center <= 0.0) & (out < 0)] = 0.0
        out[(self.center >= 1.0) & (out > 0)] = 0.0
        return out

    def _scaled_identity(self, g: np.ndarray) -> np.ndarray:
        with np.errstate(over="ignore"):
            gn = float(np.linalg.norm(g))
        if not (math.isfinite(gn) and gn > 0) and np.any(g != 0):  # squares beyond floats: ||g / s|| s
            scale = float(np.max(np.abs(g)))
            gn = scale * float(np.linalg.norm(g / scale)) if math.isfinite(scale) else math.inf
        return np.eye(self.space.dim) * (self.first_step / gn if gn > 0 and math.isfinite(gn) else 1.0)

    def _update(self, g: np.ndarray) -> None:
        """BFGS update of the inverse Hessian from the last accepted step (skipped when the curvature
        condition ``s . y > 0`` fails: the model stays positive definite)."""
        assert self.gradient is not None
        s = self._last_step
        if s is None:
            return
        y = self.gradient - g  # the change of -grad J along s
        sy = float(s @ y)
        if not sy > 1e-12 * float(np.linalg.norm(s)) * float(np.linalg.norm(y)):
            return
        yy = float(y @ y)
        if not (yy > 0 and math.isfinite(yy) and math.isfinite(sy)):  # values near the float range's ends
            return
        n = self.space.dim
        if self.inverse is None or self.n_accepted <= 1:
            self.inverse = np.eye(n) * (sy / yy)
        rho = 1.0 / sy
        left = np.eye(n) - rho * np.outer(s, y)
        self.inverse = left @ self.inverse @ left.T + rho * np.outer(s, s)

    def _figures(self) -> dict[str, Any]:
        return {
            "n_evaluations": self.n_evaluations,
            "steps_accepted": self.n_accepted,
            "tolerance": self.tolerance,
            "gradient_norm": None if self.gradient is None else float(np.linalg.norm(self.gradient)),
            "value": None if self.value is None else float(self._sign * self.value),
            "start_distance": float(np.linalg.norm(self.center - self.start)),
            "x": self.space.denormalize(self.center).tolist(),
        }

    # ------------------------------------------------------------------ the state machine

    def _batch_done(self, results: list[tuple[int, np.ndarray, float | None]]) -> None:
        self._advance(results)
        self._go_on()

    def _go_on(self) -> None:
        """Advance through batches whose points the archive holds, one after another (a loop, not a recursion:
        each such batch shortens the step or moves to a better known point, so it ends)."""
        while self._all_known and not self.stopped:
            self._all_known = False
            self._advance([])

    def _advance(self, results: list[tuple[int, np.ndarray, float | None]]) -> None:
        # the values in the order the points were proposed (ids grow in that order; tells may come in any)
        told = iter(v for _, _, v in sorted(results, key=lambda r: r[0]))
        values = [k if k is not None else next(told) for k in self._known]
        if self._phase == "gradient":
            self._after_gradient(values)
        else:
            self._after_line(values)

    def _after_gradient(self, values: list[float | None]) -> None:
        if any(v is None for v in values):
            self._finish(
                HAND_BACK,
                "quasi-newton: hands the run back to the GA: an evaluation of the finite-difference stencil failed",
                self._figures(),
            )
            return
        vals = np.asarray(values, dtype=float)
        if self._with_center:
            self.value = float(vals[0])
            vals = vals[1:]
        assert self.value is not None
        self._optimal_at_start = self.n_accepted == 0 and bool(np.all(vals < self.value))
        g = (vals - self.value) / self._offsets()
        if not np.all(np.isfinite(g)) or not np.any(g != 0):
            self.gradient = g
            self._converged_or_hand_back("the finite-difference gradient is zero (or not finite) at the center")
            return
        if self.gradient is not None:
            self._update(g)
        self.gradient = g
        H = self.inverse if self.inverse is not None else self._scaled_identity(g)
        with np.errstate(over="ignore", invalid="ignore"):
            d = self._projected(H @ g)
            if not (np.all(np.isfinite(d)) and float(d @ g) > 0):
                # not an ascent direction (or beyond floats): steepest ascent, at the first step's length
                d = self._projected(self._scaled_identity(g) @ g)
        if not np.all(np.isfinite(d)):
            self._converged_or_hand_back("the step is not finite (values beyond the float range's reach)")
            return
        self._direction = d
        self._propose_line()

    def _propose_line(self) -> None:
        d = self._direction
        with np.errstate(over="ignore"):
            length = float(np.linalg.norm(d))
        if not length >= self.min_step:
            self._converged_or_hand_back(f"no trial step longer than {self.min_step:g} (normalised units) gains")
            return
        pts: list[np.ndarray] = []
        for t in TRIALS:  # clipped at a face two trials may coincide: each point once
            with np.errstate(over="ignore"):  # a long step beyond the floats is clipped to the face all the same
                p = np.clip(self.center + t * d, 0.0, 1.0)
            if not any(np.array_equal(p, q) for q in pts) and not np.array_equal(p, self.center):
                pts.append(p)
        if not pts:
            self._converged_or_hand_back("every trial step leaves the box at the current point")
            return
        self._propose_points("line", pts)

    def _after_line(self, values: list[float | None]) -> None:
        assert self.value is not None
        ok = [(u, v) for u, v in zip(self._points, values) if v is not None]
        if ok:
            k = int(np.argmax([v for _, v in ok]))
            u, v = ok[k]
            if v > self.value:
                self._gain = v - self.value
                self._last_step = np.asarray(u, dtype=float) - self.center
                predicted = float(self.gradient @ self._last_step) if self.gradient is not None else math.inf
                if self.n_accepted == 0 and not self._gain >= ROUGH_RATIO * predicted:
                    self._finish(
                        HAND_BACK,
                        (
                            f"quasi-newton: hands the run back to the GA: its first step gained {self._gain:.3g}, "
                            f"where the finite-difference gradient predicted {predicted:.3g}: the objective is rough "
                            "at the stencil's scale (a deterministic solver's numerical noise), not a smooth basin"
                        ),
                        {**self._figures(), "predicted": predicted, "gain": self._gain},
                    )
                    return
                self.center, self.value = np.asarray(u, dtype=float), float(v)
                self.n_accepted += 1
                self._small = self._small + 1 if self._gain <= self.tolerance else 0
                if self._small >= PATIENCE:
                    self._finish(
                        "improvement-below-tolerance",
                        (
                            f"quasi-newton: {PATIENCE} steps in a row gained at most the tolerance "
                            f"{self.tolerance:.3g}: converged after {self.n_accepted} steps"
                        ),
                        self._figures(),
                    )
                    return
                self._propose_gradient()
                return
        self._direction = self._direction / SHRINK
        self._propose_line()

    def _converged_or_hand_back(self, why: str) -> None:
        if self.n_accepted == 0 and self._optimal_at_start:
            self._finish(
                "step-below-resolution",
                f"quasi-newton: {why}, and every stencil point is worse than the start: the start is an optimum at "
                "the stencil's scale",
                self._figures(),
            )
            return
        if self.n_accepted == 0:
            self._finish(
                HAND_BACK,
                (
                    f"quasi-newton: hands the run back to the GA: {why}, and no step from the start gained: "
                    "the start is not in a smooth basin at the stencil's scale (a kink, or a rough objective)"
                ),
                self._figures(),
            )
            return
        self._finish(
            "step-below-resolution", f"quasi-newton: {why}: converged after {self.n_accepted} steps", self._figures()
        )

    def _finish(self, rule: str, message: str, figures: dict[str, Any]) -> None:
        """Stop; a budget that runs out while the last step still gained beyond the tolerance hands back."""
        if rule == "max-evaluations" and self.hand_back and self.n_accepted > 0 and self._gain > self.tolerance:
            rule = HAND_BACK
            message = (
                f"quasi-newton: hands the run back to the GA: its budget of {self.max_evaluations} evaluations ran "
                f"out while its last step still gained {self._gain:.3g} (> {self.tolerance:.3g}), after "
                f"{self.n_accepted} steps: a long climb or a curved valley it does not finish"
            )
            figures = {**self._figures(), **figures}
        super()._finish(rule, message, figures)

    @property
    def best(self) -> BestPoint | None:
        """The current center: the archive point there with its value, or None while it has no evaluation
        (the start's failed or is not told yet)."""
        return best_point_at(self.archive, self.space.denormalize(self.center))
