"""Ridgeline extrapolation: follow the path of best values out of the data.

The stage starts at u*, the best one-sided maximum of the report (Property 1 holds, the
convexity of Property 2 does not), and its outward direction e* (every neighbour of u* lies on
the negative side of the hyperplane through u* with normal e*). It smooths the archive's
values with the ERM at ``eps = noise_multiple * N_L``, takes the best smoothed point of each
slice along e* as a ridge point, fits each coordinate as a polynomial in ``t = (u - u*) . e*``
and evaluates batches on that curve one step ``h`` beyond the data front (with two lateral
probes in N >= 2), refitting after each step. It stops after ``patience`` steps without an
improvement above N_L (a hand-back to the GA: the ridge ends there, its maximum is not resolved),
when the box stops the curve (``at-bounds``; a hand-back when nothing improved on the start by N_L),
or at its budget (``20 (N + 1)``).

Coordinates are normalised (the unit box), values signed so that larger is better, N_L in
objective units. The seven steps with their constants (slice count, weights, step growth):
"Ridgeline extrapolation" in the user guide, ``docs/guide/stopping-and-stages.md``.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from tao_opt.candidate import BestPoint
from tao_opt.decisions import local_spacing
from tao_opt.space import SearchSpace, as_space
from tao_opt.stages.base import Stage, check_noise_level, stage_rng
from tao_opt.stages.gradient import HAND_BACK
from tao_opt.topology.ridge import erm_smooth, fit_ridgeline, ridge_points, ridgeline_at, ridgeline_tangent
from tao_opt.validation import check_flag, check_int, check_number

__all__ = ["RidgelineExtrapolation"]

logger = logging.getLogger("tao_opt.stages.ridgeline")


class RidgelineExtrapolation(Stage):
    """Ask/tell ridgeline extrapolation beyond the data (algorithm in the module docstring).

    Args:
        start: u*, the best one-sided maximum, user units, shape ``(N,)``.
        direction: its outward direction e*, normalised coordinates, shape ``(N,)``.
        archive, space, maximize: the run's archive, space and sense.
        noise_level: N_L in objective units (None: 0).
        seed: seed of the stage's ``numpy.random.Generator`` (lateral probes).
        max_evaluations: budget (default ``20 (N + 1)``).
        step: h, normalised units, in ``[10 duplicate tolerances, sqrt(N)]`` (default the local data spacing at u*).
        degree: the largest degree of the ridgeline polynomial (default 2).
        n_slices: slices along e* (default: points behind the front / (2 (N + 1)), in [3, 8]).
        lateral: evaluate the two lateral probes per step (default True).
        patience: steps without improvement beyond N_L before stopping (default 3).
        growth: step growth after an improving step (>= 1, default 1.5; 1 keeps h fixed).
        noise_multiple: c of the smoothing eps (default 2).
        source: archive ``source`` of the records.

    Raises:
        ValueError: an argument out of range (the message names it), a zero
            direction, a start outside the box, an archive with too few points.
    """

    name = "ridgeline-extrapolation"

    def __init__(
        self,
        start: Any,
        direction: Any,
        *,
        archive: Any,
        space: SearchSpace,
        maximize: bool = True,
        noise_level: float | None = None,
        seed: int | np.random.Generator | None = None,
        max_evaluations: int | None = None,
        step: float | None = None,
        degree: int = 2,
        n_slices: int | None = None,
        lateral: bool = True,
        patience: int = 3,
        noise_multiple: float = 2.0,
        growth: float = 1.5,
        source: str = "ridgeline-extrapolation",
    ) -> None:
        space = as_space(space)
        budget = 20 * (space.dim + 1) if max_evaluations is None else max_evaluations
        super().__init__(archive=archive, space=space, maximize=maximize, source=source, max_evaluations=budget)
        x0 = space.check_points(start, argument="start", inside=True)[0]
        try:
            e = np.asarray(direction, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(
                f"direction must be a finite non-zero vector of {space.dim} coordinates, got {direction!r}"
            ) from None
        if e.shape == (space.dim,) and np.isfinite(e).all() and np.abs(e).max() > 0:
            e = e / np.abs(e).max()  # scaled first: the norm of [1e-200, 0] or [1e200, 0] is representable
        if e.shape != (space.dim,) or not np.isfinite(e).all() or not np.linalg.norm(e) > 0:
            raise ValueError(
                f"direction must be a finite non-zero vector of {space.dim} coordinates, got {direction!r}"
            )
        check_int("degree", degree, minimum=1)
        check_int("n_slices", n_slices, minimum=1, allow_none=True)
        check_int("patience", patience, minimum=1)
        noise_level = check_noise_level(noise_level)
        noise_multiple = check_number("noise_multiple", noise_multiple, minimum=0, strict=True)
        self.growth = check_number("growth", growth, minimum=1)
        self.direction = e / np.linalg.norm(e)
        self.origin = space.normalize(x0)
        self.noise_level = float(noise_level) if noise_level else 0.0
        self.degree = int(degree)
        self.lateral = check_flag("lateral", lateral)
        self.patience = int(patience)
        self._rng = stage_rng(seed)

        U, v = self._data()
        n = space.dim
        if U.shape[0] < n + 2:
            raise ValueError(f"the archive holds {U.shape[0]} points; the ridgeline needs at least N + 2 = {n + 2}")
        i0 = int(np.argmin(((U - self.origin) ** 2).sum(axis=1)))
        if step is not None:  # normalised units, beyond the duplicate distance and within the box's diagonal
            step = check_number("step", step, minimum=10.0 * float(archive.duplicate_tol), maximum=math.sqrt(n))
        self.h = float(step) if step is not None else local_spacing(U, i0)
        if not (math.isfinite(self.h) and self.h > 0):
            raise ValueError(f"step must be a finite number > 0, got {step!r} (local spacing {self.h!r})")
        smooth = erm_smooth(U, v, noise_multiple * self.noise_level)
        t = (U - self.origin) @ self.direction
        t_hi, t_lo = float(t.max()), float(t.min())
        back = t_hi - 0.5 * (t_hi - t_lo)
        in_range = int((t >= back).sum())
        s = n_slices if n_slices is not None else int(np.clip(in_range // (2 * (n + 1)), 3, 8))
        ts, rows = ridge_points(U, smooth, self.origin, self.direction, n_slices=s, t_min=back)
        self.h_base = self.h
        self.width = max(0.25 * (t_hi - back), 4.0 * self.h)
        self.ridge_t = list(ts.tolist())
        self.ridge_p = [U[r].copy() for r in rows]
        if i0 not in set(rows.tolist()):
            self.ridge_t.append(float(t[i0]))
            self.ridge_p.append(U[i0].copy())
        self.data_front = t_hi
        self.front = t_hi
        self.best_u = U[i0].copy()
        self.best_value = float(v[i0])
        self.start_value = float(v[i0])
        self._since_improvement = 0
        self._last_point: np.ndarray | None = None
        self.steps_done = 0
        self._refit()
        self._propose_step()

    # ------------------------------------------------------------------ pieces

    def _refit(self) -> None:
        order = np.argsort(self.ridge_t, kind="stable")
        t = np.asarray(self.ridge_t)[order]
        P = np.asarray(self.ridge_p)[order]
        if t.size >= 2 and np.ptp(t) > 0:
            w = 1.0 / (1.0 + ((self.front - t) / self.width) ** 2)
            self.coefs = fit_ridgeline(t, P, self.degree, weights=w)
        else:
            # a single ridge point: the straight line along e* through it
            self.coefs = np.vstack([self.direction, P[0] - t[0] * self.direction])

    def curve(self, t: float | np.ndarray) -> np.ndarray:
        """The current ridgeline at positions t along e* (normalised coordinates)."""
        return ridgeline_at(self.coefs, t)

    def _propose_step(self) -> None:
        t_new = self.front + self.h
        p = np.clip(self.curve(t_new), 0.0, 1.0)
        stuck = self._last_point is not None and np.linalg.norm(p - self._last_point) < 1e-3 * self.h
        if stuck and self.best_value <= self.start_value + self.noise_level:
            self._finish(
                HAND_BACK,
                (
                    "ridgeline-extrapolation: hands the run back to the GA: the ridgeline leaves the search box here "
                    f"and brought nothing above the start ({self._sign * self.start_value:.6g}) by more than N_L = "
                    f"{self.noise_level:.3g}"
                ),
                self._figures(),
            )
            return
        if stuck:
            self._finish(
                "at-bounds",
                (
                    "ridgeline-extrapolation: the ridgeline leaves the search box here (the clipped curve point no "
                    "longer moves); better values may lie beyond the bounds: consider expand-bounds"
                ),
                self._figures(),
            )
            return
        pts = [p]
        n = self.space.dim
        if self.lateral and n >= 2:
            tan = ridgeline_tangent(self.coefs, t_new)
            if not np.linalg.norm(tan) > 0:
                tan = self.direction
            w = self._rng.standard_normal(n)
            w -= (w @ tan) * tan
            nw = float(np.linalg.norm(w))
            if nw > 0:
                w /= nw
                pts += [p + self.h * w, p - self.h * w]
        self._t_new = t_new
        self._last_point = p
        self._propose(pts)

    def _figures(self) -> dict[str, Any]:
        return {
            "n_evaluations": self.n_evaluations,
            "steps": self.steps_done,
            "noise_level": self.noise_level,
            "h": self.h,
            "data_front": self.data_front,
            "front": self.front,
            "beyond_data": self.front - self.data_front,
            "best_value": float(self._sign * self.best_value),
            "start_value": float(self._sign * self.start_value),
            "improvement": float(self.best_value - self.start_value),
            "direction": self.direction.tolist(),
        }

    def _batch_done(self, results: list[tuple[int, np.ndarray, float | None]]) -> None:
        self.steps_done += 1
        self.front = self._t_new
        ok = [(u, v) for _, u, v in results if v is not None]
        if ok:
            k = int(np.argmax([v for _, v in ok]))
            u, val = ok[k]
            self.ridge_t.append(float((u - self.origin) @ self.direction))
            self.ridge_p.append(np.array(u, dtype=float))
            if val > self.best_value + self.noise_level:
                self._since_improvement = 0
                self.h = min(self.h * self.growth, 8.0 * self.h_base)
            else:
                self._since_improvement += 1
                self.h = self.h_base
            if val > self.best_value:
                self.best_value, self.best_u = float(val), np.array(u, dtype=float)
            self._refit()
        else:
            self._since_improvement += 1
            self.h = self.h_base
        if self._since_improvement >= self.patience and self.best_value <= self.start_value + self.noise_level:
            self._finish(
                HAND_BACK,
                (
                    f"ridgeline-extrapolation: hands the run back to the GA: {self.patience} consecutive steps along "
                    f"the ridgeline brought nothing above the start ({self._sign * self.start_value:.6g}) by more "
                    f"than N_L = {self.noise_level:.3g}; the data's rise there is not a ridge to follow"
                ),
                self._figures(),
            )
            return
        if self._since_improvement >= self.patience:
            # the ridge stopped rising: the maximum lies near its best point, but the ridge's few probes do
            # not resolve it; the GA goes on with these points in its archive (its rules decide again)
            self._finish(
                HAND_BACK,
                (
                    f"ridgeline-extrapolation: hands the run back to the GA: {self.patience} consecutive steps along "
                    f"the ridgeline brought no value above the best by more than N_L = {self.noise_level:.3g}; best "
                    f"{self._sign * self.best_value:.6g} (start {self._sign * self.start_value:.6g}), "
                    f"{self.front - self.data_front:.3g} beyond the data: the ridge ends there, its maximum is not "
                    "resolved yet"
                ),
                self._figures(),
            )
            return
        self._propose_step()

    @property
    def best(self) -> BestPoint | None:
        """The best evaluated point of the stage, or the start when none is better."""
        return self._best_point_at(self.best_u)
