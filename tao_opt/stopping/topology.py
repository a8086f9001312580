"""Topology convergence: stop when the data shows one interior maximum beyond the noise.

The rule reads the per-generation diagnostics rows that
:class:`tao_opt.monitor.TopologyMonitor` writes into ``run.history`` (and
``run.best_values``); it never runs an analysis itself, so asking it is cheap
and a resumed run (whose history is stored in the archive) decides as the
original would.
"""

from __future__ import annotations

import logging
import math
from typing import Any, Mapping, Sequence

from tao_opt.stopping.base import RunView, StopReason, StopRule
from tao_opt.stopping.rows import local_noise_known
from tao_opt.validation import check_int, check_noise_level, check_number

#: A noise-free objective (``noise_level=0``): differences below this fraction of the best value are rounding.
DETERMINISTIC_RTOL = 1e-9

__all__ = ["TopologyConvergence"]

logger = logging.getLogger("tao_opt.stopping.topology")

_CURVES = ("exact", "erm")


class TopologyConvergence(StopRule):
    """Stop the GA when, for ``generations`` consecutive generations, one basin holds the best points.

    A generation *agrees* when its history row (from
    :class:`~tao_opt.monitor.TopologyMonitor`) shows at least ``min_points``
    cleaned points, a noise level N_L (the level near the best point when the
    data gives one), exactly one interior maximum persisting at
    ``eps = noise_multiple * N_L`` on ``curve`` and it is the best point
    (the paper's anti-noise persistence), and, with ``basin=True``, a quadratic
    model of the best points that fits them within the noise with its maximum
    inside them (``basin_fits``): the evidence a single-basin verdict needs on
    sparse or GA-concentrated data, where the neighbourhood-graph count is
    trivially one. Where that count is not one, with the basin test, exactly one
    maximum persisting on the data's graph in the fitted basin model's own metric
    (the row's ``persistent_metric``, counted at the same c, N_L and curve) also
    agrees when the best point is interior: on an ill-conditioned basin the
    normalised graph links floor points to the walls and counts each as a maximum
    (design record 0024). With ``stall=True`` the best value must also have improved
    by less than N_L across the window (and, while the elite condition applies,
    the mean of the ``5 (N + 1)`` best values by less than
    ``elite_tolerance * N_L``); noise-free rows (exact repeats, or
    ``noise_level=0``) skip that test and decide on topology alone. The stop
    message names the count that decided, the noise level and its method, and
    the basin figures. Tuning and measurements: ``docs/design/``.

    Args:
        generations: k, consecutive agreeing generations (integer >= 1, default 2).
        noise_multiple: c > 0 (default 2.0).
        curve: ``"exact"`` (the neighbourhood-graph count, default) or ``"erm"``.
        min_points: fewest cleaned points before a verdict (default ``5 (N + 1)``).
        noise_level: a known N_L (objective units, >= 0; 0 declares a noise-free
            objective) used instead of the rows' estimate, by this rule only (its
            message names it ``user``); to have the recommendation and the stages
            use it too, give it to the monitor: ``TopologyMonitor(noise_level=...)``.
        elite, elite_tolerance, elite_generations, sparse_points: the elite
            condition (``"sparse"``: only below ``(N + 1) 2^N`` points, with a
            window of ``elite_generations``).
        basin: require the rows' basin test (default True).
        stall: also require the best value to have stalled below N_L (default False:
            the basin test is the evidence; True adds the stall test on noisy data).
        local_noise: require N_L measured near the best point (the row's ``noise_source``
            ``"local"``, ``"user"`` or ``"deterministic"``), not a whole-data fallback
            (default None: required exactly when the basin test is, which measures against it).

    Raises:
        ValueError: an argument out of range (the message names it).
    """

    name = "topology-convergence"

    def __init__(
        self,
        *,
        generations: int = 2,
        noise_multiple: float = 2.0,
        curve: str = "exact",
        min_points: int | None = None,
        noise_level: float | None = None,
        elite: bool | str = "sparse",
        elite_tolerance: float = 2.5,
        elite_generations: int | None = 1,
        sparse_points: int | None = None,
        basin: bool = True,
        stall: bool = False,
        local_noise: bool | None = None,
    ) -> None:
        check_int("generations", generations, minimum=1)
        check_number("noise_multiple", noise_multiple, minimum=0, strict=True)
        if curve not in _CURVES:
            raise ValueError(f"curve must be one of {_CURVES}, got {curve!r}")
        check_int("min_points", min_points, minimum=1, allow_none=True)
        check_noise_level(noise_level)
        check_number("elite_tolerance", elite_tolerance, minimum=0, strict=True)
        check_int("elite_generations", elite_generations, minimum=1, allow_none=True)
        if elite not in (True, False, "sparse"):
            raise ValueError(f"elite must be True, False or 'sparse', got {elite!r}")
        check_int("sparse_points", sparse_points, minimum=1, allow_none=True)
        self.generations = generations
        self.elite_tolerance = float(elite_tolerance)
        self.elite_generations = elite_generations
        self.sparse_points = sparse_points
        self.noise_multiple = float(noise_multiple)
        self.curve = curve
        self.min_points = min_points
        self.noise_level = None if noise_level is None else float(noise_level)
        self.elite: bool | str = elite
        if not isinstance(basin, bool):
            raise ValueError(f"basin must be True or False, got {basin!r}")
        if not isinstance(stall, bool):
            raise ValueError(f"stall must be True or False, got {stall!r}")
        if local_noise is not None and not isinstance(local_noise, bool):
            raise ValueError(f"local_noise must be True, False or None, got {local_noise!r}")
        self.basin = basin
        self.stall = stall
        self.local_noise = basin if local_noise is None else local_noise
        self._logged: set[tuple[str, int]] = set()

    # ------------------------------------------------------------------ one row

    def _log_once(self, level: int, key: str, generation: int, msg: str, *args: Any) -> None:
        if (key, generation) not in self._logged:
            self._logged.add((key, generation))
            logger.log(level, msg, *args)

    def _min_points(self, run: RunView, row: Mapping[str, Any]) -> int | None:
        if self.min_points is not None:
            return self.min_points
        space = getattr(run, "space", None)
        if space is not None:
            return 5 * (space.dim + 1)
        mp = row.get("min_points")
        return int(mp) if mp is not None else None

    def _noise(self, row: Mapping[str, Any]) -> float | None:
        if self.noise_level == 0 and not row.get("deterministic"):
            best = row.get("best_value")
            return DETERMINISTIC_RTOL * max(abs(float(best)) if best is not None else 0.0, 1e-300)
        if self.noise_level is not None and self.noise_level > 0 and not row.get("deterministic"):
            return self.noise_level
        nl = row.get("noise_level")
        if nl is None:
            return None
        nl = float(nl)
        return nl if math.isfinite(nl) and nl > 0 else None

    def _count(self, row: Mapping[str, Any], noise: float) -> int | None:
        """Interior maxima persisting at c * noise on the rule's curve, from the row."""
        key = "persistent_exact" if self.curve == "exact" else "persistent_erm"
        row_noise = row.get("noise_level")
        if self._same_eps(row, noise) and row.get(key) is not None:
            return int(row[key])
        if self.curve == "exact" and row.get("interior_prominences") is not None:
            eps = self.noise_multiple * noise
            return sum(1 for p in row["interior_prominences"] if float(p) > 2.0 * eps)
        self._log_once(
            logging.WARNING,
            "mismatch",
            int(row.get("generation", -1)),
            "topology-convergence: the history row of generation %s was computed at c=%s, N_L=%s and cannot be "
            "recounted at c=%s, N_L=%s on the %s curve; give the monitor the same settings",
            row.get("generation"),
            row.get("noise_multiple"),
            row_noise,
            self.noise_multiple,
            noise,
            self.curve,
        )
        return None

    def agrees(self, run: RunView, row: Mapping[str, Any]) -> tuple[bool, str]:
        """Whether one history row shows a single persistent interior maximum at the best point.

        Returns ``(agrees, why)`` where ``why`` is a short phrase for logs.
        """
        generation = int(row.get("generation", -1))
        n_points = row.get("n_points")
        min_points = self._min_points(run, row)
        if n_points is None or (min_points is not None and int(n_points) < min_points):
            return False, f"{n_points} points < {min_points}"
        noise = self._noise(row)
        if noise is None:
            self._log_once(
                logging.INFO,
                "noise",
                generation,
                "topology-convergence: generation %s: the noise level cannot be estimated (no close pairs, no "
                "repeated evaluations); waiting (give noise_level= to decide)",
                generation,
            )
            return False, "noise level unknown"
        if self.local_noise and self.noise_level is None and not local_noise_known(row):
            return False, "the noise level near the best point is not measured yet"
        count = self._count(row, noise)
        if count is None:
            return False, "persistence unknown"
        whole, why = self._single_on_whole_data(row, count)
        if self.basin and not row.get("basin_fits"):
            return False, "the best points do not lie in one smooth basin"
        if whole:
            return True, "one persistent interior maximum at the best point, in one smooth basin"
        if count != 1 and self.basin and self._metric_count(row, noise) == 1 and row.get("best_is_interior", False):
            return True, "one persistent interior maximum, the best point, on the graph in the basin model's metric"
        return False, why

    def _single_on_whole_data(self, row: Mapping[str, Any], count: int) -> tuple[bool, str]:
        """Whether the whole data's count is one and it is the best point (the paper's verdict)."""
        if count != 1:
            return False, f"{count} persistent interior maxima"
        if self.noise_level is None and row.get("best_is_persistent_maximum") is not None:
            if not row["best_is_persistent_maximum"]:
                return False, "the best point is not the persistent maximum"
        elif not row.get("best_is_interior", False):
            return False, "the best point is not interior"
        return True, ""

    def _metric_count(self, row: Mapping[str, Any], noise: float) -> int | None:
        """The row's ``persistent_metric``: maxima persisting at ``c N_L`` on the data's graph in the basin
        model's own metric, with those a dip cuts off from the best point (None: not in the row, or the
        row was computed at another c or N_L).

        On an ill-conditioned basin the graph in normalised coordinates links floor points to wall
        points, and each floor point is a persistent graph maximum although the values are one concave
        bowl within the noise (``tao_opt.topology.basin.metric_persistence``, design record 0024).
        """
        count = row.get("persistent_metric")
        if row.get("curve") is not None and row.get("curve") != self.curve:
            return None  # the normalised maxima it was guarded with are another curve's
        return int(count) if count is not None and self._same_eps(row, noise) else None

    def _same_eps(self, row: Mapping[str, Any], noise: float) -> bool:
        """Whether the row's counts were made at this rule's c and at N_L = ``noise``."""
        c, row_noise = row.get("noise_multiple"), row.get("noise_level")
        return (
            c is not None
            and math.isclose(float(c), self.noise_multiple, rel_tol=1e-9)
            and row_noise is not None
            and math.isclose(float(row_noise), noise, rel_tol=1e-9)
        )

    def _sparse_points(self, run: RunView, row: Mapping[str, Any]) -> int | None:
        """The data size below which the elite condition applies with ``elite="sparse"`` (None: N unknown)."""
        if self.sparse_points is not None:
            return self.sparse_points
        space = getattr(run, "space", None)
        dim = space.dim if space is not None else row.get("n_dims")
        return None if dim is None else (int(dim) + 1) * 2 ** int(dim)

    def elite_applies(self, run: RunView, row: Mapping[str, Any]) -> bool:
        """Whether the elite condition is required for the data of ``row`` (see the class docstring)."""
        if self.elite != "sparse":
            return bool(self.elite)
        limit = self._sparse_points(run, row)
        n_points = row.get("n_points")
        return limit is None or n_points is None or int(n_points) < limit

    def _elite_improvement(self, first: Mapping[str, Any], last: Mapping[str, Any], maximize: bool) -> float | None:
        """Improvement of the rows' elite mean from ``first`` to ``last`` (None: not in the rows)."""
        a, b = first.get("elite_mean"), last.get("elite_mean")
        if a is None or b is None:
            return None
        return (float(b) - float(a)) if maximize else (float(a) - float(b))

    # ------------------------------------------------------------------ the rule

    def check(self, run: RunView) -> StopReason | None:
        """Stop reason when the last ``generations`` rows agree (and, with ``stall=True``, the best value
        improved by less than N_L), else None."""
        rows: Sequence[Mapping[str, Any]] = run.history
        if not rows:
            return None
        # the elite condition (and its shorter window) belongs to the stall test: without it, the
        # window stays ``generations`` long
        with_elite = self.stall and self.elite_applies(run, rows[-1])
        k = self.elite_generations if with_elite and self.elite_generations is not None else self.generations
        if len(rows) < k + 1:
            return None
        window = rows[-k:]
        for row in window:
            ok, _why = self.agrees(run, row)
            if not ok:
                return None
        last = window[-1]
        noise = self._noise(last)
        assert noise is not None  # agrees() checked it
        values = list(run.best_values)
        if len(values) >= k + 1:
            before, now = float(values[-1 - k]), float(values[-1])
        else:
            b0, b1 = rows[-1 - k].get("best_value"), last.get("best_value")
            if b0 is None or b1 is None:
                return None
            before, now = float(b0), float(b1)
        improvement = (now - before) if run.maximize else (before - now)
        noise_free = (
            bool(last.get("deterministic")) or last.get("noise_source") == "deterministic" or self.noise_level == 0
        )
        stall = self.stall and not noise_free
        if stall and not improvement < noise:
            return None
        elite_improvement = self._elite_improvement(rows[-1 - k], last, run.maximize) if with_elite and stall else None
        if elite_improvement is not None and not elite_improvement < self.elite_tolerance * noise:
            return None
        eps = self.noise_multiple * noise
        # the rule's own noise_level decided: it is the user's, not the row's measured level
        user_level = self.noise_level is not None and self.noise_level > 0 and not last.get("deterministic")
        source = "user (the rule's noise_level)" if user_level else last.get("noise_source")
        method = None if user_level else last.get("noise_method")
        figures = {
            "generations": k,
            "noise_level": noise,
            "noise_multiple": self.noise_multiple,
            "eps": eps,
            "curve": self.curve,
            "n_points": last.get("n_points"),
            "best_value": now,
            "improvement": improvement,
            "elite_condition": with_elite,
            "elite_tolerance": self.elite_tolerance if with_elite else None,
            "elite_improvement": elite_improvement,
            "elite_size": last.get("elite_size"),
            "depth": last.get("depth"),
            "L": last.get("L"),
            "eps_single_maximum": last.get("eps_single_maximum"),
            "persistent_exact": last.get("persistent_exact"),
            "persistent_erm": last.get("persistent_erm"),
            "recommendation": last.get("recommendation"),
            "noise_source": source,
            "noise_method": method,
            "noise_global": last.get("noise_global"),
            "noise_local": last.get("noise_local"),
            "basin_fits": last.get("basin_fits"),
            "basin_ratio": last.get("basin_ratio"),
            "basin_points": last.get("basin_points"),
            "basin_model": last.get("basin_model"),
            "basin_flat": last.get("basin_flat"),
            "stall_required": stall,
        }
        whole_count = self._count(last, noise)
        by_basin = not (whole_count is not None and self._single_on_whole_data(last, whole_count)[0])
        figures["count"] = "basin metric" if by_basin else self.curve
        figures["persistent_metric"] = self._metric_count(last, noise)
        figures["metric_points"] = last.get("metric_points") if by_basin else None
        depth = last.get("depth")
        sense = "maximum" if run.maximize else "minimum"
        level_words = (
            f"the noise-free tolerance {noise:.3g}"
            if noise_free
            else f"N_L = {noise:.3g}, {source or 'estimated'}{', ' + str(method) if method else ''}"
        )
        basin_words = ""
        if self.basin and last.get("basin_points") is not None:
            ratio = last.get("basin_ratio")
            basin_words = (
                f"; a {last.get('basin_model')} model of the {last.get('basin_points')} best points fits "
                f"them within the noise (residual {'' if ratio is None else f'{ratio:.2g} x '}noise sd) "
                f"with its {sense} inside them"
            )
            if last.get("basin_flat"):
                basin_words += f" (its curvature is within the noise along {last.get('basin_flat')} direction(s))"
        count_words = (
            f"count: the data's neighbourhood graph in the metric of the basin model of the {last.get('metric_points')} "
            f"best points, 1 persistent; in normalised coordinates the {self.curve} curve counts {whole_count}"
            if by_basin
            else f"count: {self.curve} curve, "
            f"{last.get('persistent_exact') if self.curve == 'exact' else last.get('persistent_erm')} persistent"
        )
        message = (
            f"for {k} consecutive generation{'s' if k > 1 else ''} exactly one interior {sense} persisted at eps = "
            f"{self.noise_multiple:g} N_L = {eps:.3g} ({level_words}; {count_words}) "
            f"and it is the best point (value {now:.6g}, depth {depth if depth is not None else 'unknown'}, "
            f"{last.get('n_points')} points){basin_words}"
            + (f"; the best value improved by {improvement:.3g} < N_L over those generations" if stall else "")
            + (
                ""
                if elite_improvement is None
                else f", the mean of the {last.get('elite_size')} best values by {elite_improvement:.3g} < "
                f"{self.elite_tolerance:g} N_L"
                + (
                    ""
                    if self.elite != "sparse"
                    else f" (required on sparse data: {last.get('n_points')} points < {self._sparse_points(run, last)})"
                )
            )
        )
        return StopReason(self.name, message, figures)
