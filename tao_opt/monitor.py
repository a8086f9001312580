"""Continuous analysis: one topology diagnostics row per completed generation.

:class:`TopologyMonitor` is what :class:`~tao_opt.ga.optimizer.TAOptimizer` calls after each
generation with the cleaned archive. It runs the light form of the analysis
(``analyze(..., levels=0, noise_multiples=(c,), compute_mds=False)`` with the
profile's noise estimator: the maxima,
the noise level, the exact persistence diagram, the ERM at the single eps
``c * N_L`` instead of the 50-level curve; the halfspace depth of the best point
only for rows whose recommendation is not ``continue-ga``, by default), applies
the recommendation rules (:func:`tao_opt.decisions.decide`) and returns a
JSON-serialisable row that the stop rule
:class:`~tao_opt.stopping.topology.TopologyConvergence` reads.

Caching across generations: the archive only grows, so the hull tests (the
linear programs of the maxima test) of points whose neighbourhood did not
change are reused through one :class:`tao_opt.topology.maxima.HullCache` kept by
the monitor (``analyze(..., hull_cache=)``), the neighbour lists of the old
points are extended with the new points only (``neighbor_cache=``), and the
depth search starts from the previous barrier vector; below ``min_points`` no analysis runs at all.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from tao_opt.analysis import NOISE_ESTIMATORS, TooFewDistinctPoints, analyze, power_of_two_shift
from tao_opt.decisions import (
    CURVES,
    DEFAULT_MAX_MULTISTART,
    DEFAULT_NOISE_MULTIPLE,
    LOCAL_NOISE_SOURCES,
    Advice,
    LandscapeFacts,
    Recommendation,
    decide,
    default_min_points,
    landscape_facts,
)
from tao_opt.profile import settings_for
from tao_opt.space import SearchSpace, as_space
from tao_opt.topology.basin import (
    KEPT_PROMINENCES,
    BasinFit,
    dips_between,
    elite_indices,
    metric_persistence,
    model_values,
    quadratic_basin,
    repeat_target_dof,
    widening_basin,
)
from tao_opt.topology.depth import halfspace_depth
from tao_opt.topology.maxima import HullCache
from tao_opt.topology.neighbors import NeighborCache
from tao_opt.topology.noise import MIN_TREND_PAIRS
from tao_opt.topology.persistence import default_graph_k
from tao_opt.validation import check_int, check_noise_level, check_number

__all__ = ["TopologyMonitor", "ROW_FIELDS", "DEPTH_MODES"]

#: When the monitor computes the depth of the best point.
DEPTH_MODES = ("decisive", "always", "never")

logger = logging.getLogger("tao_opt.monitor")

#: Random directions of the monitor's warm-started depth search (see TopologyMonitor._depth_of_best).
_MONITOR_DIRECTIONS = 200

#: Widenings (factors of the basin test's points) the metric count may fit, to hold every persistent maximum.
CONTAINING_WIDENING = (2, 4, 8)

#: The fields of a diagnostics row (all JSON-serialisable; None when unknown).
ROW_FIELDS = (
    "n_points",
    "min_points",
    "verdict",
    "best_value",
    "noise_level",
    "noise_source",
    "noise_method",
    "noise_pairs",
    "noise_multiple",
    "eps",
    "curve",
    "persistent_exact",
    "persistent_erm",
    "persistent_one_sided_exact",
    "erm_converged",
    "best_location",
    "best_is_interior",
    "best_on_bounds",
    "best_is_persistent_maximum",
    "depth",
    "L",
    "eps_single_maximum",
    "box_distance",
    "spacing",
    "interior_prominences",
    "elite_mean",
    "elite_size",
    "recommendation",
    "analysis_seconds",
    "noise_global",
    "noise_global_method",
    "noise_local",
    "noise_local_method",
    "noise_local_dof",
    "deterministic",
    "basin_fits",
    "basin_smooth",
    "basin_sloped",
    "basin_ratio",
    "basin_model",
    "basin_points",
    "basin_flat",
    "metric_prominences",
    "persistent_metric",
    "metric_points",
    "replicate_x",
    "n_repeats",
    "best_x",
)


def default_replicate_dof(n_dims: int) -> int:
    """Degrees of freedom of the best point's own repeats the monitor asks for:
    :func:`~tao_opt.topology.basin.repeat_target_dof` (5), the local level's pool."""
    return repeat_target_dof(n_dims)


def own_monitor_conflict(name: str, value: Any, monitor: Any) -> ValueError:
    """The error for a setting of the default monitor (``profile``, ``noise_level``) given beside your own
    ``monitor``: it names the monitor call that takes it."""
    return ValueError(
        f"{name} configures the default monitor; give it to your own monitor instead "
        f"(TopologyMonitor({name}={value!r})), got monitor={monitor!r}"
    )


def default_replicate_budget(n_dims: int) -> int:
    """Repeated evaluations the monitor may ask for, in all: ``3 max(10, 2 (N + 1))``.

    Room to measure the level again at 6 to 13 successive best points as the GA moves, at
    under 5 % of a ``250 (N + 1)`` budget (30 in 2-D, 36 in 5-D, 66 in 10-D).
    """
    return 3 * max(10, 2 * (int(n_dims) + 1))


def default_basin_size(n_dims: int) -> int:
    """Best points the basin test fits: ``max((N + 1)(N + 2), 10 (N + 1))``.

    Twice the coefficients of a full quadratic, and at least twice the elite of ``5 (N + 1)``.
    """
    n = int(n_dims)
    return max((n + 1) * (n + 2), 10 * (n + 1))


class TopologyMonitor:
    """Per-generation topology diagnostics with caches.

    Args:
        noise_multiple: c in ``eps = c * N_L`` (> 0, default 2).
        min_points: fewest cleaned points before any analysis and verdict
            (default ``5 (N + 1)``); below it the row says ``"too-sparse"``.
        noise_level: a known N_L (objective units, 0 to 1e150; 0: noise-free) used instead of the
            data's estimate (needed when the data has no close pairs or repeats).
        curve: ``"exact"`` (default) or ``"erm"``: the curve the recommendation reads.
            Both counts are in every row.
        max_multistart: the most persistent maxima that get one ascent each (default 5).
        depth: when to compute the halfspace depth of the best point (its cost
            grows with M N: about a third of the light analysis at M = 5,000 in
            10-D, ``docs/benchmarks/monitor.md``): ``"decisive"`` (default) only for rows whose
            recommendation is not ``continue-ga`` (the rows a user acts on and
            the stop rule stops on), ``"always"``, or ``"never"``.
        seed: seed of the analysis' randomised searches (default 0: rows are reproducible).
        noise_estimator: the whole-data estimator (``"corrected"`` or
            ``"close-pairs"``; None, the default: the profile's).
        replicate_budget: repeated evaluations the rows may ask for in all
            (default :func:`default_replicate_budget`, ``3 max(10, 2 (N + 1))``; 0: none).
        profile: ``"default"`` or ``"paper"`` (:mod:`tao_opt.profile`): the
            analysis settings; the paper's are its ERM rule and its whole-data
            close-pair noise level.

    Attributes:
        last_report: the latest :class:`~tao_opt.report.TopologyReport` (None before
            the first analysis, and for a generation too sparse to analyse).
        last_advice: the latest :class:`~tao_opt.decisions.Advice` (None before the first row).
        last_facts: the latest :class:`~tao_opt.decisions.LandscapeFacts`.

    Raises:
        ValueError: an argument out of range (the message names it).
    """

    def __init__(
        self,
        *,
        noise_multiple: float = DEFAULT_NOISE_MULTIPLE,
        min_points: int | None = None,
        noise_level: float | None = None,
        curve: str = "exact",
        max_multistart: int = DEFAULT_MAX_MULTISTART,
        depth: str = "decisive",
        seed: int = 0,
        noise_estimator: str | None = None,
        replicate_budget: int | None = None,
        profile: str = "default",
    ) -> None:
        self.noise_multiple: float = check_number("noise_multiple", noise_multiple, minimum=0, strict=True)
        check_int("min_points", min_points, minimum=1, allow_none=True)
        self.min_points = None if min_points is None else int(min_points)
        self.noise_level = check_noise_level(noise_level)
        check_int("replicate_budget", replicate_budget, minimum=0, allow_none=True)
        self.replicate_budget = None if replicate_budget is None else int(replicate_budget)
        if curve not in CURVES:
            raise ValueError(f"curve must be one of {CURVES}, got {curve!r}")
        self.curve = curve
        check_int("max_multistart", max_multistart, minimum=2)
        self.max_multistart = int(max_multistart)
        if depth not in DEPTH_MODES:
            raise ValueError(f"depth must be one of {DEPTH_MODES}, got {depth!r}")
        self.depth = depth
        self.profile = settings_for(profile).profile.value  # ValueError naming profile
        if noise_estimator is not None and noise_estimator not in NOISE_ESTIMATORS:
            raise ValueError(f"noise_estimator must be one of {NOISE_ESTIMATORS} or None, got {noise_estimator!r}")
        self.noise_estimator = noise_estimator
        self.seed = seed
        self.last_report: Any = None
        self._last_barrier: np.ndarray | None = None
        self.last_advice: Advice | None = None
        self.last_facts: LandscapeFacts | None = None
        self._hull_cache = HullCache()
        self._neighbor_cache = NeighborCache()

    def __repr__(self) -> str:
        return (
            f"TopologyMonitor(noise_multiple={self.noise_multiple!r}, min_points={self.min_points!r}, "
            f"noise_level={self.noise_level!r}, curve={self.curve!r}, max_multistart={self.max_multistart!r}, "
            f"noise_estimator={self.noise_estimator!r}, profile={self.profile!r})"
        )

    # ------------------------------------------------------------------ analysis

    def analyze(self, X: np.ndarray, y: np.ndarray, *, space: SearchSpace | None, maximize: bool) -> Any:
        """The light analysis the rows are made of (a :class:`~tao_opt.report.TopologyReport`)."""
        return analyze(
            X,
            y,
            maximize=maximize,
            bounds=space,
            levels=0,
            noise_multiples=(self.noise_multiple,),
            compute_mds=False,
            compute_depth=self.depth == "always",
            noise_level=self.noise_level,
            noise_estimator=self.noise_estimator,
            seed=self.seed,
            profile=self.profile,
            hull_cache=self._hull_cache,
            neighbor_cache=self._neighbor_cache,
        )

    def diagnose(
        self,
        X: Any,
        y: Any,
        *,
        space: SearchSpace | Any | None,
        maximize: bool,
        generation: int,
    ) -> dict[str, Any]:
        """Analyse the data of one completed generation and return its history row.

        Args:
            X: evaluated points, user units, shape ``(M, N)`` (cleaned or raw: duplicates are merged).
            y: their values, shape ``(M,)``.
            space: the search space (or ``(lo, hi)`` pairs, or None: no box, so
                no ``expand-bounds`` verdict).
            maximize: the sense of the objective.
            generation: the generation number (for logs).

        Returns:
            A JSON-serialisable dict with the fields of :data:`ROW_FIELDS`:
            ``n_points``; ``best_value`` (user's sign); ``noise_level`` N_L,
            ``noise_source``, ``noise_method`` (the analysis' ``noise.method``) and
            ``noise_pairs`` (its number of pairs); ``eps = noise_multiple * N_L``; ``persistent_exact`` and
            ``persistent_erm``, the interior maxima persisting at eps on each
            curve; ``best_location`` (``"interior"``, ``"one-sided"``, ``"bounds"``),
            ``best_is_interior``, ``best_on_bounds``, ``best_is_persistent_maximum``;
            ``depth`` (halfspace depth of the best point, points); ``L``;
            ``eps_single_maximum`` (smallest eps leaving one interior maximum,
            exact curve); ``interior_prominences`` (largest first, at most 20, so a
            stop rule can recount at another eps); ``recommendation`` (the
            :class:`~tao_opt.decisions.Recommendation` value); ``elite_mean``, the
            mean of the ``elite_size`` best evaluations (raw values, repeats counted
            separately; ``min_points``, at most M; user's sign), which the stop rule reads as a noise-averaged
            measure of progress; ``verdict``
            (``"too-sparse"``, ``"no-noise-level"`` or ``"analysed"``);
            ``analysis_seconds``; the near-best fields (``noise_local``, ``basin_*``,
            ``metric_prominences``: prominences of the maxima on the data's graph in the
            basin model's own metric, largest first, at most 20, and ``metric_points``, the
            points of that model, both None when no basin fit holds every persistent maximum
            or eps is unknown; ``persistent_metric``: their count at eps with the maxima a dip
            cuts off, None also when the noise level was not measured near the best point;
            ``replicate_x``, ``best_x``).

        Raises:
            ValueError: non-finite or mis-shaped data (from the analysis), a bad space.
        """
        t0 = time.perf_counter()
        X_arr = np.asarray(X, dtype=float)
        y_arr = np.asarray(y, dtype=float)
        if X_arr.ndim == 1:
            X_arr = X_arr[:, None]
        if X_arr.ndim != 2 or y_arr.ndim != 1 or X_arr.shape[0] != y_arr.shape[0]:
            raise ValueError(f"X must be (M, N) and y (M,) with the same M, got shapes {np.shape(X)} and {np.shape(y)}")
        if not (np.isfinite(X_arr).all() and np.isfinite(y_arr).all()):
            raise ValueError("X and y must be finite (failed evaluations never enter the data)")
        space = None if space is None else as_space(space)
        n_dims = X_arr.shape[1]
        min_points = default_min_points(n_dims) if self.min_points is None else self.min_points
        report = None
        n_distinct = None
        if y_arr.size >= max(min_points, n_dims + 2):
            try:
                report = self.analyze(X_arr, y_arr, space=space, maximize=maximize)
            except TooFewDistinctPoints as exc:  # many repeats of a few points: no analysis yet, the run goes on
                n_distinct = exc.n_distinct
        if report is None:
            facts = _sparse_facts(X_arr, y_arr, maximize, min_points, self.noise_multiple, self.curve, self.noise_level)
            if n_distinct is not None:  # the row counts cleaned points, as the analysis would (and a resume does)
                facts = replace(facts, n_points=n_distinct)
            self.last_report = None
            verdict = "too-sparse"
            logger.info(
                "generation %s: %d distinct points, fewer than the %d needed for a topology verdict",
                generation,
                facts.n_points,
                min_points if n_distinct is None else max(min_points, n_dims + 2),
            )
        else:
            facts = landscape_facts(report, noise_multiple=self.noise_multiple, curve=self.curve, min_points=min_points)
            basin, replicate_x, metric = self._near_the_best(report, min_points, facts)
            if metric is not None and facts.noise_source in LOCAL_NOISE_SOURCES:
                facts = replace(facts, persistent_metric=metric.count)
            self.last_report = report
            if facts.n_points < min_points:
                verdict = "too-sparse"
            elif facts.noise_level is None:
                verdict = "no-noise-level"
                if report.noise.method == "few close pairs":
                    logger.info(
                        "generation %s: the noise level cannot be estimated (%d close pairs, fewer than the "
                        "%d that tell noise from the landscape's slope); no topology verdict yet",
                        generation,
                        report.noise.n_pairs,
                        MIN_TREND_PAIRS,
                    )
                else:
                    logger.info(
                        "generation %s: the noise level cannot be estimated (no pair closer than 0.5%% of "
                        "the data diameter, no repeated evaluation); no topology verdict yet",
                        generation,
                    )
            else:
                verdict = "analysed"
        advice = decide(facts, max_multistart=self.max_multistart)
        if (
            self.depth == "decisive"
            and self.last_report is not None
            and facts.depth is None
            and advice.recommendation != Recommendation.CONTINUE_GA
        ):
            facts = replace(facts, depth=self._depth_of_best(self.last_report))
            advice = decide(facts, max_multistart=self.max_multistart)
        if self.last_report is not None and advice.starts:
            advice = replace(advice, start_points=np.array([self.last_report.X[i] for i in advice.starts], dtype=float))
        self.last_facts = facts
        self.last_advice = advice
        row = _row(facts, advice, verdict, self.last_report)
        row["elite_size"], row["elite_mean"] = _elite(y_arr, maximize, min_points)
        if self.last_report is not None:
            row.update(_near_best_fields(self.last_report, basin, replicate_x, metric))
        row["analysis_seconds"] = time.perf_counter() - t0
        logger.debug("generation %s diagnostics: %s", generation, row)
        return row

    def _near_the_best(
        self, report: Any, min_points: int, facts: LandscapeFacts
    ) -> tuple[BasinFit, list[list[float]], MetricCount | None]:
        """The basin test, the repeats to ask for, and the prominences of the maxima on the data's graph in
        the metric of a basin model that holds every persistent maximum (None: no such model), from the
        report's cleaned data and noise levels."""
        J = np.asarray(report.y, dtype=float) * (1.0 if report.maximize else -1.0)
        # an exact power-of-two rescaling, as analyze() makes: the fit squares the values (1e160 overflows)
        shift = power_of_two_shift(J)
        J = np.ldexp(J, -shift)
        U = report.unit_coordinates()
        n_dims = U.shape[1]
        noise = report.noise
        level = noise.level
        # the lack-of-fit test compares the residuals over the elite with the noise there: the
        # repeats pooled over the elite when the decision level is measured near the best point
        # (where the noise grows away from the best point, the level there is below the elite's)
        fit_dof = noise.local_dof if noise.method == noise.local_method and noise.local_dof > 0 else None
        if fit_dof is not None and noise.elite_level is not None and noise.elite_dof > noise.local_dof:
            level, fit_dof = noise.elite_level, noise.elite_dof
        fit_level = (
            0.0
            if noise.deterministic
            else (float(np.ldexp(level, -shift)) if level is not None and math.isfinite(level) and level > 0 else None)
        )
        # the level's own uncertainty enters the lack-of-fit test when it was measured (F test)
        basin = widening_basin(U, J, default_basin_size(n_dims), fit_level, fit_dof)
        budget = default_replicate_budget(n_dims) if self.replicate_budget is None else self.replicate_budget
        replicate_x = _replicates(report, elite_indices(J, min_points), budget, user_noise=self.noise_level is not None)
        counted = _containing_basin(U, J, basin, fit_level, fit_dof, facts)
        metric = None if counted is None else _metric_count(report, U, J, counted, shift, facts)
        return basin, replicate_x, metric

    def _depth_of_best(self, report: Any) -> int | None:
        """Halfspace depth of the report's best point (normalised coordinates).

        Warm-started: the previous row's barrier vector joins the search's
        candidates, only :data:`_MONITOR_DIRECTIONS` random directions are
        drawn and one candidate is refined (the full analysis draws 1,000 and
        refines two). Between two generations the
        best point and its barrier move little, and the row's depth is a
        diagnostic (no rule decides on it), so the cheaper search serves.
        """
        result = halfspace_depth(
            report.unit_coordinates(),
            int(report.best_index),
            rng=np.random.default_rng(self.seed),
            n_directions=_MONITOR_DIRECTIONS,
            hints=self._last_barrier,
            n_refine=1,
        )
        self._last_barrier = result.normal
        return int(result.depth)


def _global_level(report: Any) -> float | None:
    """The report's whole-data N_L when it is an estimate the rules use (close pairs or repeats), else None."""
    noise = report.noise
    level = noise.global_level
    if (
        noise.global_method in ("close pairs", "corrected close pairs", "user")
        and level is not None
        and math.isfinite(level)
        and level > 0
    ):
        return float(level)
    rep = noise.repeat_mean_abs_difference
    if rep is not None and noise.n_repeated > 0 and math.isfinite(rep) and rep > 0:
        return float(rep)
    return None


def _replicates(report: Any, elite: np.ndarray, budget: int, *, user_noise: bool) -> list[list[float]]:
    """Points to evaluate again (user units) so that the noise is measured where the decision is made.

    None while the user gave the noise level or the budget of repeats is spent; the best point
    once when nothing was repeated yet (a noise-free objective shows itself by an exact repeat);
    then the best point again while its own repeats give fewer than :func:`default_replicate_dof`
    degrees of freedom (as many as are missing, at most ``N + 1`` a generation): where the noise
    grows away from the best point, repeats at its neighbours would overstate it there.
    """
    counts = np.asarray(report.counts, dtype=int)
    n_repeats = int((counts - 1).sum())
    left = budget - n_repeats
    noise = report.noise
    if user_noise or left <= 0 or noise.deterministic or elite.size == 0:
        return []
    if n_repeats == 0:
        picks = [int(elite[0])]
    else:
        # the best point itself, until its own repeats give the level's degrees of freedom (at
        # most N + 1 a generation): the noise is measured where the decision is made, and it
        # may grow away from there; a new best point is measured again
        best = int(elite[0])
        missing = default_replicate_dof(report.n_dims) - (int(counts[best]) - 1)
        if missing <= 0:
            return []
        picks = [best] * min(missing, int(report.n_dims) + 1)
    return [[float(v) for v in report.X[i]] for i in picks[:left]]


@dataclass(frozen=True)
class MetricCount:
    """The maxima counted in a basin model's own metric (design record 0024).

    Attributes:
        prominences: their prominences, objective units, largest first (at most ``KEPT_PROMINENCES``).
        count: the maxima persisting at the facts' eps, with those a dip cuts off from the best point.
        points: the fitted points of the model that gave the metric.
    """

    prominences: list[float]
    count: int
    points: int


def _kept(prominences: np.ndarray) -> list[float]:
    return [float(p) for p in np.sort(np.asarray(prominences, dtype=float))[::-1][:KEPT_PROMINENCES]]


def _containing_basin(
    U: np.ndarray, J: np.ndarray, basin: BasinFit, level: float | None, dof: int | None, facts: LandscapeFacts
) -> BasinFit | None:
    """The basin fit whose metric the maxima are counted in: ``basin`` when it fits and its points hold every
    maximum persisting in normalised coordinates (``facts.persistent``), else the first fit of
    :data:`CONTAINING_WIDENING` times as many best points that holds them and still fits (one smooth
    basin: within the noise, a shape, its maximum located); None when no such fit exists.

    A model fitted to a part of the data gives a metric for that part only: along a narrow floor it
    squeezes the floor's direction, and a graph there would step over a dip between two maxima of the
    floor that the fitted points do not reach. A fit that holds both maxima fits across the dip, and a
    dip beyond the noise breaks it."""
    if not basin.fits:
        return None
    wanted = set(int(r) for r in facts.persistent)
    size = basin.n_points
    fit = basin
    for factor in (1, *CONTAINING_WIDENING):
        if factor > 1:
            if factor * size > J.size:
                return None
            fit = quadratic_basin(U, J, elite_indices(J, factor * size), level, dof)
            if not fit.fits:
                return None
        if wanted <= set(fit.rows):
            return fit
    return None


def _metric_count(
    report: Any, U: np.ndarray, J: np.ndarray, basin: BasinFit, shift: int, facts: LandscapeFacts
) -> MetricCount | None:
    """The maxima on the data's graph in the basin model's own metric: their prominences (objective units,
    largest first, one-sided maxima left out) and the count at the facts' eps, with every maximum that
    persists in normalised coordinates and is cut off from the best point by a dip below the model
    (:func:`~tao_opt.topology.basin.dips_between`, within the fitted points' median distance to their
    ``N + 1``-th neighbour of the segment) added: a graph in a metric fitted to the best points squeezes a
    floor's direction and may step over a dip they do not reach; and the model's number of points. None
    when not fitted.
    ``J`` is scaled by ``2^-shift``."""
    tie = float(getattr(report, "tie_tol", 0.0) or 0.0) * float(np.ptp(J))  # the analysis's tie tolerance
    diagram = metric_persistence(basin, U, J, default_graph_k(U.shape[1]), tie=tie)
    model = model_values(basin, U)
    if diagram is None or model is None or facts.eps is None:
        return None
    # every graph maximum counts but those the analysis found one-sided (the count of the rules): a peak
    # of this graph that is no maximum in normalised coordinates still counts, so the count is never lowered
    one_sided = {int(m.index) for m in report.maxima if m.kind == "one-sided"}
    keep = np.array([int(p) not in one_sided for p in diagram.peaks], dtype=bool)
    prominences = np.ldexp(np.asarray(diagram.prominence, dtype=float), shift)
    eps = float(np.ldexp(facts.eps, -shift))
    alive = {int(p) for p, q, k in zip(diagram.peaks, diagram.prominence, keep) if k and q > 2.0 * eps}
    best = int(report.best_index)
    fitted = U[np.asarray(basin.rows, dtype=int)]
    k = min(U.shape[1] + 1, fitted.shape[0] - 1)
    radius = float(np.median(cKDTree(fitted).query(fitted, k=k + 1)[0][:, k]))
    # the residuals where the model puts a point among the fitted values (on the floor, not far down a wall
    # where a fit of the best points extrapolates): a trench across the floor is there, the walls are not
    residuals = np.where(model >= float(J[np.asarray(basin.rows, dtype=int)].min()), J - model, 0.0)
    cut_off = [
        m
        for m in facts.persistent
        if m != best and m not in alive and dips_between(U, residuals, m, best, 2.0 * eps, radius)
    ]
    return MetricCount(_kept(prominences[keep]), len(alive) + len(cut_off), basin.n_points)


def _near_best_fields(
    report: Any, basin: BasinFit, replicate_x: list[list[float]], metric: MetricCount | None
) -> dict[str, Any]:
    noise = report.noise
    glob = _global_level(report)
    return {
        "noise_global": glob,
        "noise_global_method": noise.global_method if glob is not None else None,
        "noise_local": noise.local_level,
        "noise_local_method": noise.local_method,
        "noise_local_dof": noise.local_dof,
        "deterministic": noise.deterministic,
        "n_repeats": int((np.asarray(report.counts) - 1).sum()),
        "basin_fits": basin.fits,
        "basin_smooth": basin.smooth,
        "basin_sloped": basin.sloped,
        "basin_ratio": None if not math.isfinite(basin.ratio) else float(basin.ratio),
        "basin_model": basin.model,
        "basin_points": basin.n_points,
        "basin_flat": basin.flat_dims,
        "metric_prominences": None if metric is None else metric.prominences,
        "metric_points": None if metric is None else metric.points,
        "replicate_x": replicate_x,
        "best_x": [float(v) for v in report.X[int(report.best_index)]],
    }


def _elite(y: np.ndarray, maximize: bool, size: int) -> tuple[int, float | None]:
    """Size and mean value of the ``size`` best values (at most all of them)."""
    k = min(int(size), y.size)
    if k == 0:
        return 0, None
    best = np.sort(y)[-k:] if maximize else np.sort(y)[:k]
    return k, float(best.mean())


def _sparse_facts(
    X: np.ndarray, y: np.ndarray, maximize: bool, min_points: int, c: float, curve: str, noise_level: float | None
) -> LandscapeFacts:
    best = int(np.argmax(y) if maximize else np.argmin(y)) if y.size else -1
    return LandscapeFacts(
        n_points=int(y.size),
        n_dims=int(X.shape[1]),
        min_points=int(min_points),
        noise_level=noise_level,
        noise_source="user" if noise_level is not None else "none",
        noise_multiple=c,
        eps=None if noise_level is None else c * noise_level,
        curve=curve,
        persistent_exact=None,
        persistent_erm=None,
        persistent=(),
        best_index=best,
        best_value=float(y[best]) if y.size else math.nan,
        best_kind="none",
        best_on_bounds=False,
        best_L=None,
        depth=None,
        direction=None,
        eps_single_maximum=None,
        box_distance=None,
        spacing=None,
    )


def _row(f: LandscapeFacts, advice: Advice, verdict: str, report: Any) -> dict[str, Any]:
    one_sided = None
    erm_converged = None
    if report is not None and f.eps is not None:
        for entry in report.persistence.at_noise.values():
            if math.isclose(float(entry.eps), f.eps, rel_tol=1e-9, abs_tol=1e-300):
                one_sided = int(entry.exact - entry.exact_interior)
                erm_converged = bool(entry.erm_converged)
    analysed = report is not None
    return {
        "n_points": f.n_points,
        "min_points": f.min_points,
        "verdict": verdict,
        "best_value": None if not math.isfinite(f.best_value) else float(f.best_value),
        "noise_level": f.noise_level,
        "noise_source": f.noise_source,
        "noise_method": None if report is None else report.noise.method,
        "noise_pairs": None if report is None else int(report.noise.n_pairs),
        "noise_multiple": f.noise_multiple,
        "eps": f.eps,
        "curve": f.curve,
        "persistent_exact": f.persistent_exact,
        "persistent_metric": f.persistent_metric,
        "persistent_erm": f.persistent_erm,
        "persistent_one_sided_exact": one_sided,
        "erm_converged": erm_converged,
        "best_location": f.best_location if analysed else None,
        "best_is_interior": f.best_kind == "interior" if analysed else None,
        "best_on_bounds": f.best_on_bounds if analysed else None,
        "best_is_persistent_maximum": f.best_is_persistent_maximum if analysed else None,
        "depth": f.depth,
        "L": f.best_L,
        "eps_single_maximum": f.eps_single_maximum,
        "box_distance": None if f.box_distance is None or not math.isfinite(f.box_distance) else f.box_distance,
        "spacing": f.spacing,
        "interior_prominences": list(f.interior_prominences),
        "recommendation": advice.recommendation.value,
    }
