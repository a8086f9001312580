"""Result objects of :func:`tao_opt.analyze`: the topology report and its parts.

All are frozen dataclasses with named fields. Arrays are numpy arrays; values
are in the user's units and in the user's sign (for ``maximize=False`` the
"maxima" are the minima of the objective, reported with their own values).
``to_dict()`` gives plain JSON-serialisable data (NaN and infinities become
``None``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from tao_opt.topology.basin import LOCAL_METHODS
from tao_opt.validation import check_number

__all__ = ["Maximum", "NoiseEstimate", "NoiseMultiple", "PersistenceCurve", "TopologyReport", "jsonable"]


def jsonable(value: Any) -> Any:
    """Convert numpy arrays and scalars, tuples and dataclasses to JSON data."""
    if hasattr(value, "to_dict") and callable(value.to_dict):
        return value.to_dict()
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if value is None or isinstance(value, str):
        return value
    if hasattr(value, "__dataclass_fields__"):
        return {f.name: jsonable(getattr(value, f.name)) for f in fields(value) if not f.name.startswith("_")}
    return str(value)


def _dataclass_dict(obj: Any) -> dict[str, Any]:
    return {f.name: jsonable(getattr(obj, f.name)) for f in fields(obj) if not f.name.startswith("_")}


@dataclass(frozen=True, eq=False)
class Maximum:
    """One maximum of the data (the paper's definition).

    Attributes:
        index: row in the cleaned data (``report.X``, ``report.y``).
        x: its coordinates, user units.
        value: its objective value, user units and sign.
        kind: ``"global"``, ``"local"`` or ``"one-sided"``.
        L: largest maximal neighbourhood: the number of nearest neighbours
            before the first one that is not lower (``M - 1`` for the global).
        direction: for a one-sided maximum, the unit vector ``e*`` with every
            neighbour on its negative side, in *normalised* coordinates (those
            the distances were taken in); ``None`` for interior maxima.
    """

    index: int
    x: np.ndarray
    value: float
    kind: str
    L: int
    direction: np.ndarray | None

    @property
    def interior(self) -> bool:
        """True for global and local maxima."""
        return self.kind != "one-sided"

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (arrays as lists, non-finite numbers as None)."""
        return _dataclass_dict(self)


@dataclass(frozen=True, eq=False)
class NoiseEstimate:
    """Noise level of the data.

    Attributes:
        level: ``N_L`` used by the analysis and the decisions, objective units
            (mean ``|difference|`` of two evaluations of one point), named by
            ``method``: the user's; else, with ``analyze(noise_scope="local")``
            (default), the level near the best point when the data gives one;
            else the whole-data close-pair level.
        max_discrepancy: largest ``|J^m - J^n|`` over those pairs.
        max_discrepancy_percent: the same as a percentage of the data range
            ``max y - min y`` (0 for a constant objective).
        n_pairs: number of pairs used.
        threshold: distance (normalised units) below which pairs were used.
        diameter: data diameter ``D`` (normalised units).
        method: ``"close pairs"`` (closer than 0.5 % of D), ``"nearest pairs"``
            (fallback: the shortest nearest-neighbour pairs), ``"user"``; with
            ``analyze(noise_estimator="corrected")`` also ``"corrected close
            pairs"`` (the landscape's change over the pairs removed) and ``"few
            close pairs"`` (fewer than 10: no level the recommendation rules use).
        repeat_level: pooled standard deviation of repeated evaluations of
            one point, objective units (``None`` without repeats).
        note: plain-text remarks (fallback used, constant objective, ...).
        repeat_mean_abs_difference: ``2 repeat_level / sqrt(pi)``, the mean
            ``|difference|`` of two repeats, comparable with ``level``.
        n_repeated: number of points evaluated more than once.
        estimated_level: the data's estimate (by ``estimator``) even when the user gave ``level``.
        diameter_exact, diameter_upper, diameter_method: how ``D`` was found
            (an upper bound when it is not exact).
        estimator: ``"close-pairs"`` (the paper's) or ``"corrected"``.
        close_pair_level: the paper's mean ``|J^m - J^n|`` over the pairs
            used, whatever the estimator (objective units).
        global_level, global_method: the whole-data estimate (close pairs over all the data) and its method.
        local_level, local_method, local_dof: the level near the best point
            (:func:`tao_opt.topology.basin.local_noise_level`: repeats among the
            elite, or slope-corrected pairs around the best point), its method
            and degrees of freedom; None / ``"none"`` when the data cannot tell.
        deterministic: repeated evaluations agree exactly (or the user gave 0):
            ``level`` is then a relative tolerance standing for rounding.
        elite_level, elite_dof: the repeats pooled over the elite and its neighbours (all of
            them, not the nearest to the best point first), objective units, and their degrees
            of freedom (None, 0 without repeats there): the noise where the basin test's
            residuals are, which grows away from the best point when the noise does.
        trend_p_value, trend_slope: with the corrected estimator, the one-sided
            Kendall p-value of the slope-corrected ``|J^m - J^n|`` rising with the
            pair distance, and the Theil-Sen slope when that trend was significant
            (objective units per normalised distance; None when not computed).
    """

    level: float
    max_discrepancy: float
    max_discrepancy_percent: float
    n_pairs: int
    threshold: float
    diameter: float
    method: str
    repeat_level: float | None
    note: str
    repeat_mean_abs_difference: float | None = None
    n_repeated: int = 0
    estimated_level: float = float("nan")
    diameter_exact: bool = True
    diameter_upper: float = float("nan")
    diameter_method: str = ""
    estimator: str = "close-pairs"
    close_pair_level: float = float("nan")
    trend_p_value: float | None = None
    trend_slope: float | None = None
    global_level: float = float("nan")
    global_method: str = ""
    local_level: float | None = None
    local_method: str = "none"
    local_dof: int = 0
    deterministic: bool = False
    elite_level: float | None = None
    elite_dof: int = 0

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (arrays as lists, non-finite numbers as None)."""
        return _dataclass_dict(self)


@dataclass(frozen=True, eq=False)
class NoiseMultiple:
    """Counts of maxima at ``eps = multiple * N_L`` (``report.persistence.at_noise``).

    Also readable as a mapping: ``at_noise[2.0]["exact"]``.

    Attributes:
        multiple: the factor ``c``.
        eps: ``c * N_L``, objective units.
        erm_interior, erm_one_sided: maxima of the ERM at that eps.
        exact: the graph bound ``#{p > 2 eps}`` (see :class:`PersistenceCurve`).
        exact_interior: how many of those peaks were interior at eps = 0 (a
            heuristic, not a bound).
        erm_converged: whether that ERM run converged.
        persistent_erm, persistent_exact: rows (cleaned data) of the eps = 0
            maxima that persist there, on each curve.
    """

    multiple: float
    eps: float
    erm_interior: int
    erm_one_sided: int
    exact: int
    exact_interior: int
    erm_converged: bool
    persistent_erm: tuple[int, ...]
    persistent_exact: tuple[int, ...]

    def __getitem__(self, key: str) -> Any:
        if key not in self.__dataclass_fields__:
            raise KeyError(key)
        return getattr(self, key)

    def keys(self) -> list[str]:
        return list(self.__dataclass_fields__)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (arrays as lists, non-finite numbers as None)."""
        return _dataclass_dict(self)


@dataclass(frozen=True, eq=False)
class PersistenceCurve:
    """Anti-noise persistence: counts of maxima over a grid of eps.

    Attributes:
        eps: the grid, objective units (default 50 levels from 0 to half the range).
        erm_interior, erm_one_sided: ERM counts of interior (global + local) and
            one-sided maxima per eps.
        exact: the *graph bound* ``#{p > 2 eps}``: strict maxima of the kNN
            graph (``graph_k`` neighbours) whose prominence ``p`` exceeds
            ``2 eps``. A lower bound on the paper's count of maxima for that
            graph (of the data at eps = 0, and of any eps-perturbation without
            ties, by the stability theorem); not the fewest maxima every
            perturbation can leave, and not tight (another ``k`` gives another
            bound). The name is kept for compatibility; :attr:`graph_bound`
            is the same array.
        exact_interior: how many of those peaks were interior maxima at
            eps = 0: a heuristic (a peak's kind can change under the
            perturbation), not a bound.
        erm_converged: per eps, whether the ERM met ``beta`` before the cap.
        death_eps: per eps = 0 maximum (order of ``report.maxima``), the first
            grid eps at which the ERM no longer has it (NaN: survives the grid).
        prominence: per graph maximum (``peaks``), its prominence (global:
            ``max y - min y``).
        eps_single_interior_erm: smallest grid eps with exactly one interior
            ERM maximum (None: never).
        eps_last_interior_dies_erm: smallest grid eps with none (None: never).
        eps_single_interior_exact, eps_last_interior_dies_exact: the same on
            ``exact_interior`` (so heuristic too).
        at_noise: ``c -> NoiseMultiple`` for each requested noise multiple.
        peaks: rows of the graph maxima, by decreasing prominence.
        death_eps_exact: per eps = 0 maximum, ``p / 2`` when it is a strict
            graph maximum (NaN otherwise): where it leaves the graph bound.
        erm_iterations: iterations per eps (active-set rounds plus iteration steps).
        death_eps_interior: per eps = 0 maximum, the first grid eps at which
            it is no longer an *interior* ERM maximum (gone or one-sided; NaN:
            interior over the whole grid; the eps itself for one-sided ones).
        graph_k, erm_step, erm_alpha, erm_beta, erm_max_iter, erm_solver: the settings used.
        profile: the analysis profile (``"default"`` or ``"paper"``, see :mod:`tao_opt.profile`).
    """

    eps: np.ndarray
    erm_interior: np.ndarray
    erm_one_sided: np.ndarray
    exact: np.ndarray
    exact_interior: np.ndarray
    erm_converged: np.ndarray
    death_eps: np.ndarray
    prominence: np.ndarray
    eps_single_interior_erm: float | None
    eps_last_interior_dies_erm: float | None
    eps_single_interior_exact: float | None
    eps_last_interior_dies_exact: float | None
    at_noise: dict[float, NoiseMultiple]
    peaks: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    death_eps_exact: np.ndarray = field(default_factory=lambda: np.zeros(0))
    erm_iterations: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    graph_k: int | None = None
    erm_step: str = "normalized"
    erm_alpha: float | None = None
    erm_beta: float | None = None
    erm_max_iter: int | None = None
    death_eps_interior: np.ndarray = field(default_factory=lambda: np.zeros(0))
    erm_solver: str = "active-set"
    profile: str = "default"

    @property
    def graph_bound(self) -> np.ndarray:
        """The graph bound ``#{p > 2 eps}`` per eps (the field ``exact``, under its accurate name)."""
        return self.exact

    @property
    def erm_total(self) -> np.ndarray:
        """Interior plus one-sided ERM maxima per eps."""
        return self.erm_interior + self.erm_one_sided

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (arrays as lists, non-finite numbers as None)."""
        return _dataclass_dict(self)


@dataclass(frozen=True, eq=False)
class TopologyReport:
    """What the evaluated data says about the landscape (see :func:`tao_opt.analyze`).

    Attributes:
        maxima: the maxima at eps = 0, by decreasing value.
        noise: the :class:`NoiseEstimate`.
        persistence: the :class:`PersistenceCurve`.
        best_index: row of the best point (largest value when maximising,
            smallest when minimising).
        best_is_interior: the best point is an interior (global/local) maximum.
        best_kind: its kind, or None when it is no maximum (a tie at the top).
        best_on_bounds: None without bounds; else True when a coordinate of
            the best point is within 1e-6 of a box bound in normalised units.
        depth: halfspace (Tukey) depth of the best point (None if not computed).
        depth_exact: whether ``depth`` is exact (else an upper bound from a search).
        barrier_vector: the normal ``e^H`` of the halfspace realising ``depth``,
            normalised coordinates.
        projection: each cleaned point's signed coordinate along ``e^H`` from
            the best point, normalised units (the paper's cliff plot).
        mds: the classical-MDS result (2 coordinates per point) or None.
        X, y: the cleaned data (duplicates merged), user units and sign.
        counts, spread: evaluations merged into each row and their sample
            standard deviation.
        n_points, n_dims, maximize: sizes and direction.
        bounds: the search space (a ``SearchSpace``) or None.
        normalized: whether distances were taken in normalised coordinates.
        tie_tol: relative tie tolerance used.
        notes: plain-text remarks on the analysis.
    """

    maxima: list[Maximum]
    noise: NoiseEstimate
    persistence: PersistenceCurve
    best_index: int
    best_is_interior: bool
    best_kind: str | None
    best_on_bounds: bool | None
    depth: int | None
    depth_exact: bool | None
    barrier_vector: np.ndarray | None
    projection: np.ndarray | None
    mds: Any
    X: np.ndarray
    y: np.ndarray
    counts: np.ndarray
    spread: np.ndarray
    n_points: int
    n_dims: int
    maximize: bool
    bounds: Any
    normalized: bool = True
    tie_tol: float = 0.0
    notes: tuple[str, ...] = ()
    _erm_at: Callable[[float], Sequence[int]] | None = field(default=None, repr=False)

    def unit_coordinates(self) -> np.ndarray:
        """The cleaned points ``X`` in the coordinates the analysis measured distances in.

        Scaled to the unit box by ``bounds`` when given, else by each
        coordinate's data range (a zero range counts as 1); ``X`` itself when
        the analysis kept raw units (``normalized=False``).
        """
        X = np.asarray(self.X, dtype=float)
        if not self.normalized:
            return X.copy()
        if self.bounds is not None:
            return np.asarray(self.bounds.normalize(X))
        lo, span = X.min(axis=0), np.ptp(X, axis=0)
        return (X - lo) / np.where(span > 0, span, 1.0)

    @property
    def best(self) -> Maximum | None:
        """The :class:`Maximum` of the best point (None when it is no maximum)."""
        for m in self.maxima:
            if m.index == self.best_index:
                return m
        return None

    @property
    def recommendation(self) -> Any:
        """``tao_opt.decisions.recommend(self)``: the :class:`~tao_opt.decisions.Advice` for this data."""
        from tao_opt.decisions import recommend  # imported here: decisions reads this module

        return recommend(self)

    def persistent_maxima(self, eps: float, curve: str = "exact") -> list[Maximum]:
        """The eps = 0 maxima that survive at ``eps`` (objective units).

        ``curve="exact"``: the strict graph maxima with prominence ``> 2 eps``
        (the peaks counted by the graph bound);
        ``curve="erm"``: the eps = 0 maxima still maxima of the ERM solution at
        ``eps`` (computed on demand from the stored neighbour structure;
        maxima created by the perturbation are not listed).

        Raises:
            ValueError: ``curve`` is neither "exact" nor "erm", or ``eps`` is
                negative or not finite.
        """
        check_number("eps", eps, minimum=0)
        if curve == "exact":
            p = self.persistence
            rows = set(int(r) for r in p.peaks[p.prominence > 2 * eps])
        elif curve == "erm":
            if self._erm_at is None:
                raise ValueError("this report holds no ERM context (it was not built by analyze())")
            rows = set(int(r) for r in self._erm_at(float(eps)))
        else:
            raise ValueError(f'curve must be "exact" or "erm", got {curve!r}')
        return [m for m in self.maxima if m.index in rows]

    def to_dict(self, include_data: bool = True) -> dict[str, Any]:
        """JSON-serialisable form; ``include_data=False`` leaves out X, y, projection and MDS coordinates."""
        out: dict[str, Any] = {}
        for f in fields(self):
            if f.name.startswith("_"):
                continue
            value = getattr(self, f.name)
            if not include_data and f.name in ("X", "y", "projection", "counts", "spread"):
                continue
            if f.name == "bounds":
                value = None if value is None else value.to_dict()
            if f.name == "mds" and value is not None:
                value = _mds_dict(value, include_data)
            out[f.name] = jsonable(value)
        return out

    def summary(self) -> str:
        """A plain-text account of the analysis, for a person."""
        return _summary(self)


def _mds_dict(mds: Any, include_data: bool) -> dict[str, Any]:
    data = jsonable(mds)
    if isinstance(data, dict) and not include_data:
        data.pop("coords", None)
    return data if isinstance(data, dict) else {"value": data}


def _single_and_last(single: float | None, last: float | None) -> str:
    """The summary's phrase for the smallest eps with one interior maximum and the eps where none is left."""
    first = (
        "no level leaves exactly one interior maximum"
        if single is None
        else f"one interior maximum left from eps = {_fmt(single)}"
    )
    return first + ("." if last is None else f", none from {_fmt(last)}.")


def _fmt(v: float | None) -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.4g}"


def _summary(r: TopologyReport) -> str:
    sense = "maxima" if r.maximize else "minima (analysed as maxima of -y)"
    lines = [
        f"Topology of {r.n_points} distinct points in {r.n_dims} dimension{'s' if r.n_dims != 1 else ''} ({sense}).",
    ]
    n_int = sum(m.interior for m in r.maxima)
    lines.append(
        f"{len(r.maxima)} {'maxima' if r.maximize else 'minima'} at eps = 0: "
        f"{n_int} interior, {len(r.maxima) - n_int} one-sided."
    )
    for m in r.maxima[:10]:
        extra = "" if m.direction is None else " e*=" + np.array2string(m.direction, precision=3, max_line_width=200)
        lines.append(
            f"  #{m.index:<6d} {m.kind:<9s} value={m.value:.6g} L={m.L:<6d} x="
            + np.array2string(np.asarray(m.x), precision=4, max_line_width=200)
            + extra
        )
    if len(r.maxima) > 10:
        lines.append(f"  ... and {len(r.maxima) - 10} more")
    b = r.best
    where = (
        "an interior (global) maximum"
        if r.best_is_interior
        else ("a one-sided maximum: on the boundary of the data" if b is not None else "not a strict maximum (tie)")
    )
    lines.append(f"Best point #{r.best_index} (value {r.y[r.best_index]:.6g}) is {where}.")
    if r.best_on_bounds is not None:
        lines.append("  It lies on the search-box bounds." if r.best_on_bounds else "  It lies inside the search box.")
    if r.depth is not None:
        lines.append(f"  Halfspace depth {r.depth} ({'exact' if r.depth_exact else 'search: an upper bound'}).")
    n = r.noise
    measured = n.method in LOCAL_METHODS or n.method == "user" or n.deterministic
    use = (
        "the decisions use it"
        if measured
        else "the persistence counts below use it; the stop rules wait for a level measured near the best point"
    )
    lines.append(f"Noise level N_L = {_fmt(n.level)} ({n.method}); {use}.")
    lines.append(
        f"  Near the best point: {_fmt(n.local_level)} ({n.local_method}, {n.local_dof} "
        f"{'degrees of freedom' if n.local_method.startswith('repeats') else 'pairs'}); over all the data: "
        f"{_fmt(n.global_level)} ({n.global_method}, {n.n_pairs} pairs); largest discrepancy "
        f"{_fmt(n.max_discrepancy)} = {_fmt(n.max_discrepancy_percent)} % of the range."
    )
    if n.repeat_level is not None:
        lines.append(
            f"  Repeated evaluations: pooled std {_fmt(n.repeat_level)} "
            f"(mean |difference| {_fmt(n.repeat_mean_abs_difference)}) over {n.n_repeated} points."
        )
    if n.note:
        lines.append(f"  Note: {n.note}")
    p = r.persistence
    if p.eps.size:
        lines.append(f"Persistence over {p.eps.size} levels of eps from 0 to {_fmt(float(p.eps[-1]))}:")
        lines.append(f"  ERM: {_single_and_last(p.eps_single_interior_erm, p.eps_last_interior_dies_erm)}")
        lines.append(
            f"  graph bound (interior heuristic): "
            f"{_single_and_last(p.eps_single_interior_exact, p.eps_last_interior_dies_exact)}"
        )
        if not p.erm_converged.all():
            lines.append(f"  WARNING: the ERM hit the iteration cap at {int((~p.erm_converged).sum())} levels.")
    for c, row in p.at_noise.items():
        lines.append(
            f"  at eps = {c:g} N_L = {_fmt(row.eps)}: ERM {row.erm_interior} interior + "
            f"{row.erm_one_sided} one-sided; graph bound {row.exact} ({row.exact_interior} interior at eps = 0)."
        )
    for note in r.notes:
        lines.append(f"Note: {note}")
    return "\n".join(lines)
