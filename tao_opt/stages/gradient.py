"""Gradient ascent on noisy data: a local regression gradient, a trust-region line search.

Algorithm (normalised coordinates, values signed so that larger is better; N_L
the noise level, sigma = N_L sqrt(pi) / 2 the noise standard deviation it implies):

1. **Probe.** Around the current center c, evaluate c again and the 2N points
   ``c +- h q_k`` of a stencil along a random orthonormal basis ``q_k`` (seeded
   generator); a point beyond a face is replaced by ``c -+ 2 h q_k`` (one-sided), then
   clipped to the box. The spacing h is chosen so that the expected
   change over it is above the noise: ``h = noise_steps * N_L / |g|`` (default
   3 N_L), with g the latest gradient estimate, clipped to ``[min_step, max_step]``
   (default ``[1e-3, 0.2]``). The first h is that rule applied to a fit on the
   archive neighbours of the start, or the local data spacing when that fit shows no gradient.
2. **Fit.** A weighted least-squares model ``y ~ a + g.d (+ sum q_i d_i^2)`` over
   all archive points near c (Gaussian weights of scale h, radius 2.5 h; the
   diagonal quadratic terms when enough points allow residual degrees of
   freedom), with the sandwich covariance of the coefficients, the noise floor
   being sigma (:func:`tao_opt.topology.regression.local_regression`).
3. **Stop tests.** (a) The gradient is within its own uncertainty: the Wald
   statistic ``g^T Cov^-1 g`` is below the 95% chi-square quantile with N degrees
   of freedom. The stencil is then widened (h doubled, or set to the step-1 rule's
   ``noise_steps * N_L / |g|`` for the estimate g when that is wider, up to ``max_step``;
   at most :data:`WIDENINGS` times in a row) in case the change over h was drowned by the
   noise; if it is still insignificant the stage stops. (b) The fitted value at the center improved by
   less than N_L over ``patience`` (2) consecutive accepted steps.
4. **Step.** A trust-region step of length at most Delta (starting at 2 h): the
   Newton step ``-g_i / (2 q_i)`` when the quadratic model is concave in every
   coordinate, else the steepest-ascent direction. Three trial points at 0.5, 1
   and 1.5 times the step are evaluated (one batch, clipped to the box). The best
   trial is accepted when its value exceeds the fitted value at c; Delta then
   becomes twice the distance moved when the farthest trial won, else that
   distance (at least h). When no trial is better, Delta is divided by 4 and the
   step retried; below ``min_step`` the stage stops. An accepted step whose new
   fitted center value is more than N_L below the old one was a noise fluke: it
   is undone and Delta divided by 4.

5. **Newton finish.** Before stopping on (3a), (3b) or a trust radius below
   ``min_step``, the stage fits the diagonal quadratic model around the center
   (weight scale h, then 2 h when the first fit is not concave or fails) and,
   when every curvature is negative (the model is concave there) and its
   stationary point ``c - g_i / (2 q_i)`` lies within the fit's reach (at most
   2 h of that fit from c, where the stencil has data) and inside the box, it
   evaluates that point ``finish_repeats`` times (default 4, one batch). The
   point becomes the center when the mean of those evaluations exceeds the
   fitted value at c; then the stage stops with the original reason (the
   figures say whether the finish was kept). A GA point already within about
   one N_L of the optimum has a gradient the stencil cannot resolve, but its
   curvature still locates the optimum; this step is what improves it.
   ``finish_repeats=0`` switches it off.
6. **Refinement at a sharp top.** Before that finish, when the fitted value at c lies more than
   :data:`MISFIT_Z` (3) standard errors below the mean of c's own evaluations (the model rounds off a
   top sharper than the stencil: a kink, a cone's tip), the stage probes again at h / 4, its spacing
   capped at twice that from then on, at most :data:`REFINEMENTS` (3) times; the stop tests then apply
   at the finer scale, and a gradient still within its uncertainty widens the stencil up to that cap,
   so that each refinement halves the spacing it stops at (design record 0031).

``best`` is the current center (the archive's mean value there). The stage also
stops at its evaluation budget (default ``40 (N + 1)``).
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from tao_opt.candidate import BestPoint
from tao_opt.runcore import best_point_at, cleaned_row_at
from tao_opt.space import SearchSpace, as_space
from tao_opt.stages.base import Stage, check_noise_level, stage_rng
from tao_opt.topology.regression import LocalModel, gradient_is_significant, local_regression, noise_sd_from_level
from tao_opt.validation import check_int, check_number

__all__ = ["GradientAscent", "default_budget", "HAND_BACK"]

#: The stop-reason rule of a stage that gives the run back to the GA (the pipeline reads it).
HAND_BACK = "hand-back"
#: Widenings of the stencil, in a row, while the gradient is within its uncertainty.
WIDENINGS = 3
#: Refinements of the stencil (h / 4 each) where the local model misses the center's own mean.
REFINEMENTS = 3
#: Standard errors by which the fitted value at the center may fall below the center's mean before
#: the stencil is refined: a top sharper than the stencil (a kink, a cone's tip) that the model rounds off.
MISFIT_Z = 3.0

logger = logging.getLogger("tao_opt.stages.gradient")


def default_budget(n_dims: int) -> int:
    """Default evaluation budget of one ascent: ``40 (N + 1)``."""
    return 40 * (int(n_dims) + 1)


class GradientAscent(Stage):
    """Ask/tell gradient ascent from one point, for noisy objectives (algorithm in the module docstring).

    Args:
        start: the start point, user units, shape ``(N,)`` (inside the box).
        archive: the run's archive (data source and sink).
        space: the search space.
        maximize: the sense of the objective (False: descent).
        noise_level: N_L in objective units (None or 0: only the residuals measure the noise).
        seed: seed of the stage's own ``numpy.random.Generator`` (stencil rotation).
        max_evaluations: budget of told results (default ``40 (N + 1)``).
        step: initial stencil spacing h, normalised units (default: the rule of step 1).
        max_step, min_step: bounds of h and of the trust radius, normalised units.
        noise_steps: the change ``|g| h`` aimed at, in noise levels (default 3).
        significance: level of the gradient test (default 0.95).
        patience: consecutive accepted steps improving by less than N_L before stopping (default 2).
        finish_repeats: evaluations of the Newton finishing point (step 5; default 4, 0 switches it off).
        source: archive ``source`` of the stage's records.

    Raises:
        ValueError: an argument out of range (the message names it), a start
            outside the box.
    """

    name = "gradient-ascent"

    def __init__(
        self,
        start: Any,
        *,
        archive: Any,
        space: SearchSpace,
        maximize: bool = True,
        noise_level: float | None = None,
        seed: int | np.random.Generator | None = None,
        max_evaluations: int | None = None,
        step: float | None = None,
        max_step: float = 0.2,
        min_step: float = 1e-3,
        noise_steps: float = 3.0,
        significance: float = 0.95,
        patience: int = 2,
        finish_repeats: int = 4,
        source: str = "gradient-ascent",
    ) -> None:
        space = as_space(space)
        budget = default_budget(space.dim) if max_evaluations is None else max_evaluations
        super().__init__(archive=archive, space=space, maximize=maximize, source=source, max_evaluations=budget)
        x0 = space.check_points(start, argument="start", inside=True)
        if x0.shape[0] != 1:
            raise ValueError(f"start must be one point, got {x0.shape[0]}")
        noise_level = check_noise_level(noise_level)
        self.max_step = check_number("max_step", max_step, minimum=0, strict=True)
        self.min_step = check_number("min_step", min_step, minimum=0, strict=True)
        if self.min_step >= self.max_step:
            raise ValueError(f"min_step ({min_step!r}) must be smaller than max_step ({max_step!r})")
        self.noise_steps = check_number("noise_steps", noise_steps, minimum=0, strict=True)
        check_number("significance", significance, minimum=0, strict=True, maximum=1)
        check_int("patience", patience, minimum=1)
        check_int("finish_repeats", finish_repeats, minimum=0)
        self.significance = float(significance)
        self.patience = int(patience)
        self.finish_repeats = int(finish_repeats)
        self._finish_pending: tuple[str, str, np.ndarray, float] | None = None
        self._finish_figures: dict[str, Any] | None = None
        self.noise_level = float(noise_level) if noise_level else 0.0
        self._noise_sd = noise_sd_from_level(self.noise_level)
        self._rng = stage_rng(seed)
        self.center = space.normalize(x0[0])
        self.start = self.center.copy()
        self.model: LocalModel | None = None
        self.center_value: float | None = None
        self._prev: tuple[np.ndarray, LocalModel, float] | None = None
        self._widened = 0
        self._small = 0
        self._refinements = 0
        self._ceiling = math.inf  # the stencil's largest spacing after a refinement (step 6)
        self._phase = "probe"
        self.n_accepted = 0
        if step is not None:
            self.h = min(max(check_number("step", step, minimum=0, strict=True), self.min_step), self.max_step)
        else:
            self.h = self._initial_step()
        self.trust = 2.0 * self.h
        self._propose_probe()

    # ------------------------------------------------------------------ pieces

    def _clip_h(self, h: float) -> float:
        return float(min(max(h, self.min_step), self.max_step, self._ceiling))

    def _initial_step(self) -> float:
        U, v = self._data()
        n = self.space.dim
        if U.shape[0] < 2 * (n + 1) + 1:
            return self._clip_h(0.05)
        d = np.sqrt(((U - self.center) ** 2).sum(axis=1))
        near = np.sort(d)[1 : 2 * (n + 1) + 1]
        spacing = float(np.median(near)) if near.size else 0.05
        try:
            model = local_regression(U, v, self.center, max(spacing, 1e-6), noise_sd=self._noise_sd)
        except ValueError:
            return self._clip_h(spacing)
        gnorm = float(np.linalg.norm(model.gradient))
        if gradient_is_significant(model, self.significance) and gnorm > 0 and self.noise_level > 0:
            return self._clip_h(max(spacing, self.noise_steps * self.noise_level / gnorm))
        return self._clip_h(max(spacing, 2 * self.min_step))

    def _propose_probe(self) -> None:
        n = self.space.dim
        Q, _ = np.linalg.qr(self._rng.standard_normal((n, n)))
        pts = [self.center.copy()]
        for k in range(n):
            for side in (1.0, -1.0):
                p = self.center + side * self.h * Q[:, k]
                if np.any((p < 0.0) | (p > 1.0)):
                    # beyond a face the clipped point would collapse onto the center's side: a
                    # one-sided pair (h and 2 h inward) keeps the difference over h
                    p = self.center - 2.0 * side * self.h * Q[:, k]
                pts.append(p)
        self._phase = "probe"
        self._propose(pts)

    def _fit(self) -> LocalModel:
        U, v = self._data()
        n = self.space.dim
        radius = 2.5 * self.h
        inside = int((np.sqrt(((U - self.center) ** 2).sum(axis=1)) <= radius).sum())
        quadratic = inside >= 3 * n + 2
        return local_regression(
            U,
            v,
            self.center,
            self.h,
            quadratic=quadratic,
            noise_sd=self._noise_sd,
            radius=radius,
            min_points=(2 * n + 1) if quadratic else (n + 2),
        )

    def _step_vector(self, model: LocalModel) -> np.ndarray:
        g = model.gradient
        q = model.curvature
        if q is not None and np.all(q < 0):
            d = -g / (2.0 * q)
        else:
            gn = float(np.linalg.norm(g))
            d = g / gn * self.trust if gn > 0 else np.zeros_like(g)
        norm = float(np.linalg.norm(d))
        if norm > self.trust:
            d = d * (self.trust / norm)
        return d

    def _propose_line(self) -> None:
        assert self.model is not None
        d = self._step_vector(self.model)
        pts: list[np.ndarray] = []
        for t in (0.5, 1.0, 1.5):
            p = np.clip(self.center + t * d, 0.0, 1.0)
            if np.linalg.norm(p - self.center) > 1e-9 and not any(np.allclose(p, o) for o in pts):
                pts.append(p)
        if not pts:
            if float(np.linalg.norm(d)) <= 1e-9:  # a zero step: converged, not stopped by the box
                self._finish(
                    "step-below-resolution",
                    f"gradient-ascent: the model's step from the current point is {float(np.linalg.norm(d)):.3g} "
                    "(normalised units): the ascent has converged",
                    self._figures(),
                )
                return
            self._finish(
                "at-bounds",
                "gradient-ascent: the ascent direction points out of the box at the current point",
                self._figures(),
            )
            return
        self._phase = "line"
        self._propose(pts)

    def _figures(self) -> dict[str, Any]:
        m = self.model
        return {
            "n_evaluations": self.n_evaluations,
            "steps_accepted": self.n_accepted,
            "noise_level": self.noise_level,
            "h": self.h,
            "trust_radius": self.trust,
            "gradient_norm": None if m is None else float(np.linalg.norm(m.gradient)),
            "gradient_se": None if m is None else float(np.linalg.norm(m.gradient_se)),
            "wald": None if m is None else m.wald,
            "value_estimate": None if m is None else float(self._sign * m.value),
            "refinements": self._refinements,
            "x": self.space.denormalize(self.center).tolist(),
        }

    # ------------------------------------------------------------------ the state machine

    def _batch_done(self, results: list[tuple[int, np.ndarray, float | None]]) -> None:
        if self._phase == "probe":
            self._after_probe()
        elif self._phase == "finish":
            self._after_finish(results)
        else:
            self._after_line(results)

    def _after_probe(self) -> None:
        try:
            model = self._fit()
        except ValueError as exc:
            self._finish("too-few-points", f"gradient-ascent: cannot fit the local model ({exc})", self._figures())
            return
        nl = self.noise_level
        if self._prev is not None and self.center_value is not None:
            improvement = model.value - self.center_value
            if improvement < -nl and nl > 0:
                # the accepted trial was a noise fluke: undo it
                self.center, self.model, self.center_value = self._prev
                self._prev = None
                self.trust /= 4.0
                self._small += 1
                logger.debug("gradient-ascent: step undone (fitted value fell by %.3g)", -improvement)
                if self._stop_small():
                    return
                if self.trust < self.min_step:
                    self._finish_resolution()
                    return
                self._propose_line()
                return
            self._small = self._small + 1 if improvement < nl else 0
        self.model = model
        self.center_value = model.value
        self._prev = None
        if self._stop_small():
            return
        gn = float(np.linalg.norm(model.gradient))
        if not gradient_is_significant(model, self.significance):
            # widen: twice h, or the spacing over which the estimated gradient would change the
            # value by noise_steps N_L (step 1's rule) when that is wider, at most WIDENINGS times
            wider = self._clip_h(max(2.0 * self.h, self.noise_steps * nl / gn if gn > 0 and nl > 0 else 0.0))
            if self._widened < WIDENINGS and wider > self.h * (1 + 1e-9):
                self.h = wider
                self._widened += 1
                self._propose_probe()
                return
            self._stop_with_finish(
                "gradient-within-uncertainty",
                (
                    f"gradient-ascent: the estimated gradient |g| = {gn:.3g} is within its "
                    f"uncertainty (Wald {model.wald:.3g} below the chi-square {self.significance:.0%} quantile, N = "
                    f"{self.space.dim}) at stencil spacing h = {self.h:.3g}; value there {self._sign * model.value:.6g}"
                ),
            )
            return
        if nl > 0 and gn > 0:
            self._next_h = self._clip_h(self.noise_steps * nl / gn)
        else:
            self._next_h = self.h
        self._propose_line()

    def _stop_small(self) -> bool:
        if self._small >= self.patience:
            self._stop_with_finish(
                "improvement-below-noise",
                (
                    f"gradient-ascent: the fitted value improved by less than N_L = {self.noise_level:.3g} over "
                    f"{self.patience} consecutive steps"
                ),
            )
            return True
        return False

    def _finish_resolution(self) -> None:
        if self.n_accepted == 0 and self.model is not None and gradient_is_significant(self.model, self.significance):
            self._finish(
                HAND_BACK,
                (
                    f"gradient-ascent: hands the run back to the GA: the local model's gradient is significant (Wald "
                    f"{self.model.wald:.3g}) but no step along it improved, down to a trust radius of {self.trust:.3g}; "
                    "the start is not in one smooth basin a local method can climb"
                ),
                self._figures(),
            )
            return
        self._stop_with_finish(
            "step-below-resolution",
            f"gradient-ascent: no trial step improved; the trust radius {self.trust:.3g} fell below {self.min_step:.3g}",
        )

    def _finish(self, rule: str, message: str, figures: dict[str, Any]) -> None:
        """Stop; a budget that runs out while the gradient is still significant hands the run back."""
        if (
            rule == "max-evaluations"
            and self.model is not None
            and gradient_is_significant(self.model, self.significance)
        ):
            rule = HAND_BACK
            message = (
                f"gradient-ascent: hands the run back to the GA: its budget of {self.max_evaluations} "
                f"evaluations ran out while the gradient was still significant (Wald {self.model.wald:.3g}, "
                f"{self.n_accepted} steps accepted): a curved valley or a long climb the local method does "
                "not finish"
            )
            figures = {**self._figures(), **figures}
        super()._finish(rule, message, figures)

    # ------------------------------------------------------------------ Newton finish (step 5)

    def _newton_point(self) -> tuple[np.ndarray, float, float] | None:
        """The stationary point of a concave diagonal-quadratic fit near the center, or None.

        Returns ``(point, predicted value there, fit scale)`` (normalised units, signed values).
        """
        U, v = self._data()
        n = self.space.dim
        for scale in dict.fromkeys((self.h, self._clip_h(2.0 * self.h))):
            try:
                model = local_regression(
                    U,
                    v,
                    self.center,
                    scale,
                    quadratic=True,
                    noise_sd=self._noise_sd,
                    radius=2.5 * scale,
                    min_points=2 * n + 2,
                )
            except ValueError:
                continue
            q = model.curvature
            if q is None or not np.all(q < 0):
                continue
            d = -model.gradient / (2.0 * q)
            dist = float(np.linalg.norm(d))
            if dist > 2.0 * scale or dist < 1e-9:
                logger.debug(
                    "gradient-ascent: Newton point at %.3g from the center, beyond 2 h = %.3g", dist, 2 * scale
                )
                continue
            p = self.center + d
            if np.any(p < 0.0) or np.any(p > 1.0):
                continue
            predicted = float(model.value + model.gradient @ d + q @ (d * d))
            return p, predicted, scale
        return None

    def _misfit(self) -> float | None:
        """The fitted value at the center less the mean of the center's own evaluations, in standard errors
        (None: no model, no noise level, or the center evaluated once). Repeats that agree exactly (a
        deterministic objective's roughness, the noise level given by the user) count as one evaluation: their
        mean averages no noise away."""
        i = cleaned_row_at(self.archive, self.space.denormalize(self.center))
        if self.model is None or i is None or not self._noise_sd > 0:
            return None
        merged = self.archive.cleaned()
        n = int(merged.counts[i])
        if n < 2:  # the center itself, evaluated twice
            return None
        if not merged.spread[i] > 0:
            n = 1
        se = math.hypot(self._noise_sd / math.sqrt(n), self.model.value_se)
        return float((self.model.value - self._sign * float(merged.y[i])) / se) if se > 0 else None

    def _refine(self) -> bool:
        """Step 6: where the fitted value at the center lies more than :data:`MISFIT_Z` standard errors below
        the center's own mean, the stencil is too wide for the top (a sharp one the model rounds off): probe
        again at h / 4, with the spacing capped at 2 h / 4 from then on, at most :data:`REFINEMENTS` times."""
        z = self._misfit()
        h = self.h / 4.0
        room = self.max_evaluations - self.n_evaluations
        if (
            z is None
            or not z < -MISFIT_Z
            or self._refinements >= REFINEMENTS
            or h < self.min_step
            or room < 2 * self.space.dim + 1 + self.finish_repeats
        ):
            return False
        self._refinements += 1
        self._ceiling = 2.0 * h
        self.h, self.trust = h, 2.0 * h
        self._small = self._widened = 0
        self._prev = None
        logger.debug("gradient-ascent: the model misses the center by %.3g se; stencil refined to h = %.3g", z, h)
        self._propose_probe()
        return True

    def _stop_with_finish(self, rule: str, message: str) -> None:
        """Stop with ``rule``; first refine the stencil where the model misses the center (step 6), then try the
        Newton finishing point once when budget remains."""
        if self._finish_figures is None and self._refine():
            return
        room = self.max_evaluations - self.n_evaluations
        if self._finish_figures is None and self.finish_repeats > 0 and room >= self.finish_repeats:
            found = self._newton_point()
            self._finish_figures = {"tried": found is not None}
            if found is not None:
                p, predicted, scale = found
                self._finish_pending = (rule, message, p, predicted)
                self._finish_figures.update(
                    {
                        "distance": float(np.linalg.norm(p - self.center)),
                        "scale": scale,
                        "predicted": float(self._sign * predicted),
                    }
                )
                self._phase = "finish"
                self._propose([p] * self.finish_repeats)
                return
        self._finish(rule, message, {**self._figures(), "newton_finish": self._finish_figures})

    def _after_finish(self, results: list[tuple[int, np.ndarray, float | None]]) -> None:
        assert self._finish_pending is not None and self._finish_figures is not None
        rule, message, p, _predicted = self._finish_pending
        self._finish_pending = None
        values = [val for _, _, val in results if val is not None]
        reference = self.center_value if self.center_value is not None else -math.inf
        mean = float(np.mean(values)) if values else -math.inf
        kept = bool(values) and mean > reference
        self._finish_figures.update(
            {
                "kept": kept,
                "mean": float(self._sign * mean) if values else None,
                "reference": None if self.center_value is None else float(self._sign * reference),
            }
        )
        if kept:
            self.center = np.array(p, dtype=float)
            self.center_value = mean
            message += (
                f"; the Newton finishing point (mean of {len(values)} evaluations "
                f"{self._sign * mean:.6g} > fitted value {self._sign * reference:.6g} at the previous center) "
                "is the result"
            )
        else:
            message += "; the Newton finishing point was not better and was dropped"
        logger.debug("gradient-ascent: Newton finish %s", self._finish_figures)
        self._finish(rule, message, {**self._figures(), "newton_finish": self._finish_figures})

    def _after_line(self, results: list[tuple[int, np.ndarray, float | None]]) -> None:
        assert self.model is not None and self.center_value is not None
        ok = [(u, v) for _, u, v in results if v is not None]
        if ok:
            k = int(np.argmax([v for _, v in ok]))
            u_best, v_best = ok[k]
            if v_best > self.center_value:
                moved = float(np.linalg.norm(u_best - self.center))
                farthest = k == len(ok) - 1 and len(ok) > 1
                self._prev = (self.center.copy(), self.model, self.center_value)
                self.center = np.array(u_best, dtype=float)
                self.trust = min(max(2.0 * moved if farthest else moved, self.h), 0.5)
                self.h = getattr(self, "_next_h", self.h)
                self._widened = 0
                self.n_accepted += 1
                self._propose_probe()
                return
        self.trust /= 4.0
        if self.trust < self.min_step:
            self._finish_resolution()
            return
        self._propose_line()

    @property
    def best(self) -> BestPoint | None:
        """The current center: the archive point there with the mean of its evaluations, or None while it has
        none (every evaluation there failed).

        The stage moves on its fitted values, so ``best`` is not compared with the start here: the pipeline's
        noise-aware comparison does that, evaluating both again when they lie within the noise
        (:mod:`tao_opt.pipeline`). Used alone, compare ``best`` with the start yourself."""
        return best_point_at(self.archive, self.space.denormalize(self.center))
