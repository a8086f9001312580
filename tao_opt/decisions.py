"""What to do next, read from a topology report: the :class:`Recommendation` and its :class:`Advice`.

The decision is taken on a few *facts* read from a :class:`~tao_opt.report.TopologyReport`
(:func:`landscape_facts`): the noise level N_L (the report's decision level: near the best
point when the data gives one), the interior maxima that persist at
``eps = noise_multiple * N_L`` on the chosen persistence curve, and where the best
point lies. The rules, in the order they are applied (first match wins):

1. ``continue-ga`` when the cleaned data holds fewer than ``min_points`` points
   (default ``5 (N + 1)``, :func:`default_min_points`): too sparse to tell.
2. ``continue-ga`` when N_L cannot be estimated (no close pairs, no repeated
   evaluations) and no ``noise_level`` was given: nothing can be called
   "beyond the noise".
3. ``expand-bounds`` when the data presses against the search box at the best
   point: the best point lies on the box bounds or within one local data spacing
   (at least ``WALL_TOLERANCE``, 0.1 % of the box) of a face (``EXPAND_BOUNDS_SPACING_FACTOR``; for a one-sided best point, along
   its outward direction e*), and the data rises into that face: the slope at
   the face along its outward normal, extrapolated from a local regression with
   linear and diagonal quadratic terms around the best point, exceeds
   ``WALL_SLOPE_Z`` (3) standard errors (a maximum between the point and the face
   gives a negative slope there). This comes before the multimodality rules: a
   GA packed against a box face leaves clusters along it that look like
   separate maxima.
4. ``gradient-ascent`` from an interior best point when the count is not one
   but ``persistent_metric`` is: one maximum persists on the data's graph in the
   metric of a quadratic basin model that fits the best points (an
   ill-conditioned basin's floor points, linked to its walls in normalised
   coordinates, are not separate maxima there; design record 0024).
5. ``continue-ga`` when more than ``max_multistart`` (default 5) interior maxima
   persist: a multimodal landscape the GA has not resolved.
6. ``multistart-gradient-ascent`` when 2 to ``max_multistart`` interior maxima
   persist: one local ascent from each (starts: those maxima, best first), then
   from each persistent one-sided maximum, whose values rise toward data not
   sampled (at most ``max_multistart`` starts in all; design record 0035).
7. ``ridgeline-extrapolation`` when the best point is one-sided (on the
   boundary of the sampled data) and at most one interior maximum persists
   (rule 3 did not apply): better values probably lie outside the data. Near
   the box, the ridgeline may end on it at once (``at-bounds``).
8. ``gradient-ascent`` when exactly one interior maximum persists and it is the
   best point: the GA can stop, a local method finishes the job.
9. ``continue-ga`` otherwise (no maximum stands out of the noise).

All distances are in normalised coordinates (the unit box of the search
space, or of the data range when the report has no bounds).
"""

from __future__ import annotations

import enum
import logging
import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from scipy.spatial import cKDTree

from tao_opt.analysis import noise_free_tolerance
from tao_opt.topology.basin import LOCAL_METHODS
from tao_opt.topology.regression import local_regression, noise_sd_from_level
from tao_opt.validation import check_int, check_noise_level, check_number

__all__ = [
    "Recommendation",
    "Advice",
    "LandscapeFacts",
    "recommend",
    "decide",
    "landscape_facts",
    "default_min_points",
    "box_exit_distance",
    "local_spacing",
    "DEFAULT_NOISE_MULTIPLE",
    "DEFAULT_MAX_MULTISTART",
    "MIN_POINTS_PER_DIMENSION",
    "EXPAND_BOUNDS_SPACING_FACTOR",
    "CURVES",
]

logger = logging.getLogger("tao_opt.decisions")

#: Default c in eps = c * N_L: a maximum persists when it survives every
#: perturbation of twice the noise level (the paper's rotor data needed ~1.7 N_L).
DEFAULT_NOISE_MULTIPLE = 2.0
#: At most this many persistent interior maxima get one local ascent each; more
#: means the GA has not resolved the landscape yet.
DEFAULT_MAX_MULTISTART = 5
#: Noise sources a verdict may decide with: measured near the best point, given by the user, or the
#: noise-free tolerance (not a whole-data fallback: real noise is rarely constant).
LOCAL_NOISE_SOURCES = ("local", "user", "deterministic")
#: Default minimum number of cleaned points before any verdict: this many times N + 1
#: (a maximum needs N + 1 lower neighbours; five such neighbourhoods is the least
#: data on which "one maximum" means anything).
MIN_POINTS_PER_DIMENSION = 5
#: expand-bounds when the box lies within this many local data spacings along e*.
EXPAND_BOUNDS_SPACING_FACTOR = 1.0
#: A best point this close to a face (normalised units, 0.1 % of the box) is against it whatever
#: the local spacing: points clustered there by the GA and a stage's stencil drive that to zero.
WALL_TOLERANCE = 1e-3
#: An interior best point at the box wall counts as "rising into the wall" when the
#: local regression slope towards the wall exceeds this many standard errors.
WALL_SLOPE_Z = 3.0
#: The persistence curves a decision can read.
CURVES = ("exact", "erm")


class Recommendation(str, enum.Enum):
    """The next method, as a string enum (``Recommendation.GRADIENT_ASCENT == "gradient-ascent"``)."""

    CONTINUE_GA = "continue-ga"
    GRADIENT_ASCENT = "gradient-ascent"
    MULTISTART = "multistart-gradient-ascent"
    RIDGELINE = "ridgeline-extrapolation"
    EXPAND_BOUNDS = "expand-bounds"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True, eq=False)
class Advice:
    """A recommendation with its explanation.

    Attributes:
        recommendation: the method to run next.
        text: one paragraph for a person, with the figures (eps, N_L, depth, L,
            number of persistent maxima); ``str(advice)`` is this text.
        figures: the same figures by name (JSON-serialisable).
        starts: cleaned-data indices (rows of the report's data) of the maxima a
            local method should start from, best first.
        direction: the outward direction e* (unit vector, normalised coordinates)
            for ``ridgeline-extrapolation`` and ``expand-bounds``, else None.
        start_points: the points of ``starts`` in user units, shape ``(k, N)``,
            best first (None when the advice was made without the data's coordinates).

    ``advice == Recommendation.GRADIENT_ASCENT`` and ``advice == "gradient-ascent"``
    compare the recommendation.
    """

    recommendation: Recommendation
    text: str
    figures: dict = field(default_factory=dict)
    starts: list[int] = field(default_factory=list)
    direction: np.ndarray | None = None
    start_points: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.recommendation, Recommendation):
            try:  # a plain string such as "gradient-ascent" names the member
                object.__setattr__(self, "recommendation", Recommendation(self.recommendation))
            except ValueError:
                raise ValueError(
                    f"recommendation must be one of {[r.value for r in Recommendation]}, got {self.recommendation!r}"
                ) from None

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Advice):
            return (
                self.recommendation == other.recommendation and self.starts == other.starts and self.text == other.text
            )
        if isinstance(other, (Recommendation, str)):
            return self.recommendation.value == str(other)
        return NotImplemented

    def __hash__(self) -> int:
        return hash(self.recommendation.value)

    def __str__(self) -> str:
        return self.text

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form."""
        return {
            "recommendation": self.recommendation.value,
            "text": self.text,
            "figures": dict(self.figures),
            "starts": list(self.starts),
            "direction": None if self.direction is None else [float(v) for v in self.direction],
            "start_points": None if self.start_points is None else np.asarray(self.start_points, dtype=float).tolist(),
        }


# ---------------------------------------------------------------------- pure numerics


def default_min_points(n_dims: int) -> int:
    """Default minimum number of cleaned points before a verdict: ``5 (N + 1)``.

    Raises:
        ValueError: ``n_dims < 1``.
    """
    check_int("n_dims", n_dims, minimum=1)
    return MIN_POINTS_PER_DIMENSION * (int(n_dims) + 1)


def box_exit_distance(
    u: np.ndarray, direction: np.ndarray, lower: np.ndarray | float = 0.0, upper: np.ndarray | float = 1.0
) -> float:
    """Distance from ``u`` along the unit vector ``direction`` to the boundary of the box.

    Args:
        u: (N,) a point (inside the box or on it).
        direction: (N,) direction; it is normalised here.
        lower, upper: the box (default the unit box), same coordinates as ``u``.

    Returns:
        The largest ``t >= 0`` with ``lower <= u + t * e <= upper`` (0 when ``u`` is
        on a face the direction leaves through; ``inf`` for a zero direction).

    Raises:
        ValueError: ``u`` and ``direction`` are not finite vectors of one length.
    """
    u = np.asarray(u, dtype=float)
    e = np.asarray(direction, dtype=float)
    if u.ndim != 1 or e.shape != u.shape:
        raise ValueError(f"u and direction must be (N,) vectors of one length, got shapes {u.shape} and {e.shape}")
    if not (np.isfinite(u).all() and np.isfinite(e).all()):
        raise ValueError("u and direction must be finite")
    norm = float(np.linalg.norm(e))
    if not norm > 0:
        return math.inf
    e = e / norm
    lo = np.broadcast_to(np.asarray(lower, dtype=float), u.shape)
    hi = np.broadcast_to(np.asarray(upper, dtype=float), u.shape)
    t = math.inf
    with np.errstate(divide="ignore", invalid="ignore"):
        pos = e > 1e-12
        neg = e < -1e-12
        if pos.any():
            t = min(t, float(np.min((hi[pos] - u[pos]) / e[pos])))
        if neg.any():
            t = min(t, float(np.min((lo[neg] - u[neg]) / e[neg])))
    return max(t, 0.0)


def local_spacing(U: np.ndarray, index: int, k: int | None = None, *, tree: cKDTree | None = None) -> float:
    """Local spacing of the data near ``U[index]``: the median nearest-neighbour distance
    of its ``k`` nearest points (default ``2 (N + 1)``, itself included).

    Args:
        U: (M, N) points (normalised coordinates), M >= 2.
        index: the row of the point.
        k: size of the neighbourhood.
        tree: a ``cKDTree`` of ``U`` to reuse.

    Returns:
        The spacing in the units of ``U`` (0 only when points coincide).

    Raises:
        ValueError: ``U`` is not 2-D, or ``index`` is not one of its rows.
    """
    U = np.asarray(U, dtype=float)
    if U.ndim != 2 or U.shape[0] == 0:
        raise ValueError(f"U must be an (M, N) array with M >= 1, got shape {U.shape}")
    m, n = U.shape
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not -m <= index < m:
        raise ValueError(f"index must be a row of U (0 to {m - 1}), got {index!r}")
    if m < 2:
        return 0.0
    k = 2 * (n + 1) if k is None else int(k)
    k = max(1, min(k, m))
    tree = cKDTree(U) if tree is None else tree
    _, near = tree.query(U[index], k=k)
    near = np.atleast_1d(near)
    d, _ = tree.query(U[near], k=2)
    return float(np.median(np.asarray(d).reshape(len(near), 2)[:, 1]))


# ---------------------------------------------------------------------- facts


@dataclass(frozen=True)
class LandscapeFacts:
    """The figures the decision rules read (see the module docstring).

    Attributes:
        n_points: cleaned data points M.
        n_dims: N.
        min_points: the minimum number of points for a verdict.
        noise_level: N_L in objective units, or None when it cannot be estimated.
        noise_source: ``"data"`` (the report's close-pair estimate), ``"repeats"``
            (no close pairs; the spread of repeated evaluations), ``"user"`` or
            ``"none"`` (no close pairs and no repeats: N_L is unknown and the
            report's nearest-pair fallback is *not* used, since it mixes the
            landscape's own variation into the noise and would make maxima look
            less persistent than they are).
        noise_multiple: c.
        eps: ``c * N_L`` (objective units) or None.
        curve: ``"exact"`` or ``"erm"``: the curve ``persistent`` is read on.
        persistent_exact: interior maxima persisting at eps on the exact curve (or None).
        persistent_erm: the same on the ERM curve (or None when not computed).
        persistent: cleaned-data indices of the interior maxima persisting on
            ``curve``, best first (empty when not known).
        best_index: cleaned-data index of the best point.
        best_value: its value (user's sign).
        best_kind: ``"interior"`` or ``"one-sided"`` (or ``"none"`` when it is no maximum).
        best_on_bounds: True when the best point lies on the search-box bounds.
        best_L: L of the best point (largest maximal neighbourhood) or None.
        depth: halfspace depth of the best point (points), or None.
        direction: e* of the best point when one-sided (normalised coords), else None.
        eps_single_maximum: smallest eps leaving one interior maximum on the exact
            curve (objective units), or None.
        box_distance: distance from the best point to the box along e* (normalised), or None.
        spacing: local data spacing near the best point (normalised), or None.
        interior_prominences: prominences (exact persistence) of the interior
            graph maxima, largest first (at most 20), objective units.
        wall_distance: distance from the best point to the nearest box face
            (normalised), or None without a box.
        wall_normal: the outward unit normal of that face.
        wall_slope, wall_slope_se: the slope at the box face along
            ``wall_normal``, extrapolated from a local regression (linear and
            diagonal quadratic terms) around the best point, and its standard error
            (objective units per normalised unit); computed only when the face
            is within reach of the data near the best point: ``wall_distance``
            at most the larger of the local spacing and the distance to the
            ``4 (2N + 1)``-th nearest point.
        persistent_metric: interior maxima persisting at eps on the data's graph in the metric of
            a quadratic basin model that fits the best points (``tao_opt.topology.basin``), or
            None when no such model fits (the monitor fills it; ``landscape_facts`` does not).
        persistent_one_sided: cleaned-data indices of the one-sided maxima persisting at eps on
            ``curve``, best first: the values rise toward a region without data there (the paper's
            one-sided maxima); a multistart also ascends from them (design record 0035).
    """

    n_points: int
    n_dims: int
    min_points: int
    noise_level: float | None
    noise_source: str
    noise_multiple: float
    eps: float | None
    curve: str
    persistent_exact: int | None
    persistent_erm: int | None
    persistent: tuple[int, ...]
    best_index: int
    best_value: float
    best_kind: str
    best_on_bounds: bool
    best_L: int | None
    depth: int | None
    direction: np.ndarray | None
    eps_single_maximum: float | None
    box_distance: float | None
    spacing: float | None
    interior_prominences: tuple[float, ...] = ()
    wall_distance: float | None = None
    wall_normal: np.ndarray | None = None
    wall_slope: float | None = None
    wall_slope_se: float | None = None
    maximize: bool = True
    persistent_metric: int | None = None
    persistent_one_sided: tuple[int, ...] = ()

    @property
    def best_on_box(self) -> bool:
        """The best point lies on the box bounds or within ``WALL_TOLERANCE`` of a face: the data presses on the box."""
        return self.best_on_bounds or (self.wall_distance is not None and self.wall_distance <= WALL_TOLERANCE)

    @property
    def rises_into_wall(self) -> bool:
        """An interior best point near a box face (``wall_slope`` was computed), the data rising towards that face."""
        return (
            self.wall_distance is not None
            and self.wall_slope is not None
            and self.wall_slope_se is not None
            and self.wall_slope > WALL_SLOPE_Z * self.wall_slope_se
        )

    @property
    def n_persistent(self) -> int | None:
        """Persistent interior maxima on the chosen curve."""
        return self.persistent_exact if self.curve == "exact" else self.persistent_erm

    @property
    def best_location(self) -> str:
        """``"bounds"`` when on the box bounds, else ``"interior"`` or ``"one-sided"``."""
        if self.best_on_bounds:
            return "bounds"
        return "interior" if self.best_kind == "interior" else "one-sided"

    @property
    def best_is_persistent_maximum(self) -> bool:
        """The best point is an interior maximum that persists on the chosen curve."""
        return self.best_kind == "interior" and self.best_index in self.persistent


def _finite_or_none(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _check_options(noise_multiple: Any, curve: Any, max_multistart: Any, min_points: Any, noise_level: Any) -> None:
    check_number("noise_multiple", noise_multiple, minimum=0, strict=True)
    if curve not in CURVES:
        raise ValueError(f"curve must be one of {CURVES}, got {curve!r}")
    check_int("max_multistart", max_multistart, minimum=2)
    check_int("min_points", min_points, minimum=1, allow_none=True)
    check_noise_level(noise_level)


def landscape_facts(
    report: Any,
    *,
    noise_multiple: float = DEFAULT_NOISE_MULTIPLE,
    curve: str = "exact",
    min_points: int | None = None,
    noise_level: float | None = None,
    noise_source: str = "user",
) -> LandscapeFacts:
    """Read the decision figures from a topology report (see :class:`LandscapeFacts`).

    Args:
        report: a :class:`~tao_opt.report.TopologyReport`.
        noise_multiple: c > 0 in ``eps = c * N_L``.
        curve: ``"exact"`` or ``"erm"``.
        min_points: minimum cleaned points for a verdict (default ``5 (N + 1)``).
        noise_level: N_L to use instead of the report's (objective units, >= 0;
            0: noise-free, the relative tolerance 1e-9 of the elite's scale); when None,
            the report's estimate.
        noise_source: what ``noise_level`` is, for the figures and messages
            (``"user"``, ``"local"``: measured near the best point, ``"deterministic"``).

    Raises:
        ValueError: an option out of range (the message names it).
    """
    _check_options(noise_multiple, curve, 2, min_points, noise_level)
    return _facts_from_report(report, float(noise_multiple), curve, min_points, noise_level, noise_source)


def _noise_of(report: Any, noise_level: float | None, noise_source: str = "user") -> tuple[float | None, str]:
    """N_L to decide with and where it comes from (see :func:`landscape_facts`)."""
    if noise_level is not None and float(noise_level) == 0.0:  # noise-free: the analysis's relative tolerance
        J = np.asarray(report.y, dtype=float)
        return noise_free_tolerance(J if report.maximize else -J, int(report.n_dims)), "deterministic"
    if noise_level is not None:
        return float(noise_level), noise_source
    noise = report.noise
    method = getattr(noise, "method", "")
    level = _finite_or_none(getattr(noise, "level", None))
    if method == "user":
        return level, "user"
    if method.startswith("noise-free") and level is not None:
        return level, "deterministic"
    if method in LOCAL_METHODS and level is not None:
        return level, "local"
    if method in ("close pairs", "corrected close pairs") and level is not None:
        return level, "data"
    repeat = _finite_or_none(getattr(noise, "repeat_mean_abs_difference", None))
    if repeat is not None and getattr(noise, "n_repeated", 0) > 0:
        return repeat, "repeats"
    return None, "none"


def _by_kind(maxima: Any) -> tuple[list[int], list[int]]:
    """The rows of ``maxima`` (in their order), interior ones and one-sided ones apart."""
    found = list(maxima)
    return (
        [int(m.index) for m in found if m.kind != "one-sided"],
        [int(m.index) for m in found if m.kind == "one-sided"],
    )


def _facts_from_report(
    report: Any, c: float, curve: str, min_points: int | None, noise_level: float | None, noise_source: str = "user"
) -> LandscapeFacts:
    n_points, n_dims = int(report.n_points), int(report.n_dims)
    min_pts = default_min_points(n_dims) if min_points is None else int(min_points)
    nl, source = _noise_of(report, noise_level, noise_source)
    eps = None if nl is None else c * nl
    if eps is not None and not math.isfinite(eps):
        raise ValueError(f"noise_multiple = {c!r} times N_L = {nl!r} overflows float64; give a smaller noise_multiple")
    maxima = list(report.maxima)
    interior_rows = {int(m.index) for m in maxima if m.kind != "one-sided"}
    pers = report.persistence
    peaks = np.asarray(getattr(pers, "peaks", np.zeros(0, dtype=int)), dtype=int)
    prom = np.asarray(getattr(pers, "prominence", np.zeros(0)), dtype=float)
    interior_peak = np.array([int(p) in interior_rows for p in peaks], dtype=bool)
    interior_prom = np.sort(prom[interior_peak])[::-1] if peaks.size else np.zeros(0)
    eps_single = None
    if interior_prom.size == 1:
        eps_single = 0.0
    elif interior_prom.size >= 2:
        eps_single = float(interior_prom[1] / 2.0)
    p_exact: int | None = None
    p_erm: int | None = None
    rows_exact: list[int] = []
    rows_erm: list[int] | None = None
    sided_exact: list[int] = []
    sided_erm: list[int] = []
    if eps is not None:
        entry = None
        for row in getattr(pers, "at_noise", {}).values():
            if math.isclose(float(row.eps), eps, rel_tol=1e-9, abs_tol=1e-300):
                entry = row
                break
        alive = set(int(p) for p in peaks[prom > 2.0 * eps]) if peaks.size else set()
        rows_exact, sided_exact = _by_kind(m for m in maxima if int(m.index) in alive)
        p_exact = len(rows_exact)
        if entry is not None:
            p_erm = int(entry.erm_interior)
            erm_alive = set(int(r) for r in entry.persistent_erm)
            rows_erm, sided_erm = _by_kind(m for m in maxima if int(m.index) in erm_alive)
        elif curve == "erm":
            rows_erm, sided_erm = _by_kind(report.persistent_maxima(eps, curve="erm"))
            p_erm = len(rows_erm)
    persistent = rows_exact if curve == "exact" else (rows_erm or [])
    persistent_sided = sided_exact if curve == "exact" else sided_erm
    best = report.best
    best_kind = "none" if best is None else ("one-sided" if best.kind == "one-sided" else "interior")
    direction = None
    if best is not None and best.direction is not None:
        direction = np.asarray(best.direction, dtype=float)
        norm = float(np.linalg.norm(direction))
        direction = direction / norm if norm > 0 else None
    box_distance = spacing = None
    wall_distance = wall_normal = wall_slope = wall_slope_se = None
    space = getattr(report, "bounds", None)
    if getattr(report, "normalized", True) and space is not None:
        U = report.unit_coordinates()
        b = int(report.best_index)
        spacing = local_spacing(U, b)
        if direction is not None:
            box_distance = box_exit_distance(U[b], direction)
        face = np.concatenate([U[b], 1.0 - U[b]])
        j = int(np.argmin(face))
        wall_distance = float(max(face[j], 0.0))
        wall_normal = np.zeros(n_dims)
        wall_normal[j % n_dims] = -1.0 if j < n_dims else 1.0
        k_wall = min(U.shape[0], 4 * (2 * n_dims + 1))
        wall_reach = float(np.sort(np.sqrt(((U - U[b]) ** 2).sum(axis=1)))[k_wall - 1])
        if best_kind != "none" and wall_distance <= max(
            EXPAND_BOUNDS_SPACING_FACTOR * spacing, wall_reach, WALL_TOLERANCE
        ):
            wall_slope, wall_slope_se = _slope_towards(U, report, b, wall_normal, wall_distance, nl)
    depth = getattr(report, "depth", None)
    return LandscapeFacts(
        n_points=n_points,
        n_dims=n_dims,
        min_points=min_pts,
        noise_level=nl,
        noise_source=source,
        noise_multiple=c,
        eps=eps,
        curve=curve,
        persistent_exact=p_exact,
        persistent_erm=p_erm,
        persistent=tuple(persistent),
        persistent_one_sided=tuple(persistent_sided),
        best_index=int(report.best_index),
        best_value=float(report.y[int(report.best_index)]),
        best_kind=best_kind,
        best_on_bounds=bool(getattr(report, "best_on_bounds", False) or False),
        best_L=None if best is None else int(best.L),
        depth=None if depth is None else int(depth),
        direction=direction,
        eps_single_maximum=eps_single,
        box_distance=box_distance,
        spacing=spacing,
        interior_prominences=tuple(float(p) for p in interior_prom[:20]),
        wall_distance=wall_distance,
        wall_normal=wall_normal,
        wall_slope=wall_slope,
        wall_slope_se=wall_slope_se,
        maximize=bool(getattr(report, "maximize", True)),
    )


def _slope_towards(
    U: np.ndarray, report: Any, b: int, normal: np.ndarray, wall_distance: float, noise_level: float | None
) -> tuple[float | None, float | None]:
    """Slope, at the box face, of the (maximisation-sense) values along its outward ``normal``, and its standard error.

    A weighted regression around row ``b`` with linear and diagonal quadratic
    terms, ``v ~ a + g.d + sum q_i d_i^2``, extrapolated to the face: the slope
    there is ``g_n + 2 q_n w`` (``w`` the distance to the face, n the face's
    axis, signs along the outward normal), so that a maximum between the best
    point and the face gives a negative slope and one beyond the face a
    positive one. Fitted over the ``K = 4 (2N + 1)`` nearest points, then
    ``4 K`` and ``16 K`` (a GA packs its points against a wall, so a small
    neighbourhood may not resolve the slope above the noise); the first
    neighbourhood whose slope differs from zero by more than ``WALL_SLOPE_Z``
    standard errors decides, else the largest one.
    """

    m, n = U.shape
    base = 4 * (2 * n + 1)
    if m < base:
        return None, None
    axis = int(np.argmax(np.abs(normal)))
    s_n = float(np.sign(normal[axis]))
    c = np.zeros(1 + 2 * n)
    c[1 + axis] = s_n
    c[1 + n + axis] = 2.0 * wall_distance
    d = np.sqrt(((U - U[b]) ** 2).sum(axis=1))
    order = np.argsort(d, kind="stable")
    sign = 1.0 if getattr(report, "maximize", True) else -1.0
    v = sign * np.asarray(report.y, dtype=float)
    slope = se = None
    for k in (base, 4 * base, 16 * base):
        k = min(k, m)
        near = order[:k]
        scale = float(d[near].max()) or 1.0
        try:
            model = local_regression(
                U[near],
                v[near],
                U[b],
                scale,
                quadratic=True,
                radius=np.inf,
                min_points=k,
                noise_sd=noise_sd_from_level(noise_level),
            )
        except ValueError:
            break
        coef = np.concatenate([[model.value], model.gradient, model.curvature])
        slope = float(c @ coef)
        se = float(np.sqrt(max(c @ model.coef_cov @ c, 0.0)))
        if abs(slope) > WALL_SLOPE_Z * se or k == m:
            break
    return slope, se


# ---------------------------------------------------------------------- the rules


def _fmt(v: float | None, spec: str = ".3g") -> str:
    return "unknown" if v is None else format(v, spec)


def decide(facts: LandscapeFacts, *, max_multistart: int = DEFAULT_MAX_MULTISTART) -> Advice:
    """Apply the recommendation rules (module docstring) to ``facts``.

    Raises:
        TypeError: ``facts`` is not a :class:`LandscapeFacts`.
        ValueError: ``max_multistart`` is not an integer >= 2.
    """
    if not isinstance(facts, LandscapeFacts):
        raise TypeError(f"facts must be a LandscapeFacts (from landscape_facts()), got {type(facts).__name__}")
    check_int("max_multistart", max_multistart, minimum=2)
    f = facts
    figures: dict[str, Any] = {
        "n_points": f.n_points,
        "min_points": f.min_points,
        "noise_level": f.noise_level,
        "noise_source": f.noise_source,
        "noise_multiple": f.noise_multiple,
        "eps": f.eps,
        "curve": f.curve,
        "n_persistent": f.n_persistent,
        "persistent_exact": f.persistent_exact,
        "persistent_metric": f.persistent_metric,
        "persistent_erm": f.persistent_erm,
        "best_value": f.best_value,
        "best_location": f.best_location,
        "depth": f.depth,
        "L": f.best_L,
        "eps_single_maximum": f.eps_single_maximum,
        "box_distance": f.box_distance,
        "spacing": f.spacing,
        "max_multistart": int(max_multistart),
        "wall_distance": f.wall_distance,
        "wall_slope": f.wall_slope,
        "wall_slope_se": f.wall_slope_se,
        "best_on_box": f.best_on_box,
    }
    R = Recommendation

    def advice(
        rec: Recommendation, text: str, starts: Sequence[int] = (), direction: np.ndarray | None = None
    ) -> Advice:
        return Advice(rec, text, figures, [int(s) for s in starts], direction)

    if f.n_points < f.min_points:
        rule = (
            f" (= {MIN_POINTS_PER_DIMENSION} (N + 1), N = {f.n_dims})"
            if f.min_points == MIN_POINTS_PER_DIMENSION * (f.n_dims + 1)
            else ""  # a caller's own min_points: no formula to quote
        )
        return advice(
            R.CONTINUE_GA,
            (
                f"continue-ga: the archive holds {f.n_points} cleaned points, fewer than the {f.min_points}"
                f"{rule} needed before a topology verdict; too sparse to tell."
            ),
        )
    if f.noise_level is None or f.eps is None:
        return advice(
            R.CONTINUE_GA,
            (
                "continue-ga: the noise level N_L cannot be estimated (no pair of points is close enough and no point "
                "was evaluated twice), so no maximum can be called persistent; waiting for more data "
                "(give noise_level= to decide with a known noise level)."
            ),
        )
    n = f.n_persistent
    one, many = ("maximum", "maxima") if f.maximize else ("minimum", "minima")
    count = (
        "an unknown number of interior " + many + " persist"
        if n is None
        else (f"{n} interior {one if n == 1 else many} persist{'s' if n == 1 else ''}")
    )
    base = (
        f"at eps = {f.noise_multiple:g} N_L = {_fmt(f.eps)} (N_L = {_fmt(f.noise_level)}, {f.noise_source}), "
        f"{count} on the {f.curve} curve ({f.n_points} points)"
    )
    where = (
        f"the best point (value {f.best_value:.6g}) is {f.best_location}, depth {_fmt(f.depth, 'd') if f.depth is not None else 'unknown'}, "
        f"L = {f.best_L if f.best_L is not None else 'unknown'}"
    )
    if n is None:
        return advice(R.CONTINUE_GA, f"continue-ga: the persistence on the {f.curve} curve is not known; {base}.")
    e = f.direction
    if (
        f.best_kind == "one-sided"
        and f.rises_into_wall
        and (
            f.best_on_bounds
            or (
                f.box_distance is not None
                and f.spacing is not None
                and f.box_distance <= EXPAND_BOUNDS_SPACING_FACTOR * f.spacing
            )
        )
    ):
        return advice(
            R.EXPAND_BOUNDS,
            (
                f"expand-bounds: {base}; {where}: it is one-sided, the search box stops the data there "
                f"(distance to the box along e* {_fmt(f.box_distance)} <= {EXPAND_BOUNDS_SPACING_FACTOR:g} x local "
                f"spacing {_fmt(f.spacing)}, normalised units{', on the bounds' if f.best_on_bounds else ''}) and "
                f"the data rises into the face (slope {_fmt(f.wall_slope)} > {WALL_SLOPE_Z:g} standard errors "
                f"{_fmt(f.wall_slope_se)}). Better values probably lie outside the box: consider wider bounds."
            ),
            [f.best_index],
            e,
        )
    if (
        f.best_kind == "interior"
        and f.rises_into_wall
        and f.spacing is not None
        and (
            f.best_on_bounds
            or (
                f.wall_distance is not None
                and f.wall_distance <= max(EXPAND_BOUNDS_SPACING_FACTOR * f.spacing, WALL_TOLERANCE)
            )
        )
    ):
        return advice(
            R.EXPAND_BOUNDS,
            (
                f"expand-bounds: {base}; {where}: it lies {_fmt(f.wall_distance)} from a face of the search box "
                f"(normalised units; local spacing {_fmt(f.spacing)}) and the data rises towards that face (slope "
                f"{_fmt(f.wall_slope)} > {WALL_SLOPE_Z:g} standard errors {_fmt(f.wall_slope_se)}). The {one} is "
                "probably beyond the bound: consider wider bounds."
            ),
            [f.best_index],
            f.wall_normal,
        )
    if n != 1 and f.persistent_metric == 1 and f.best_kind == "interior":
        # an ill-conditioned basin: the normalised graph links floor points to the walls and counts each
        # as a maximum; on the graph in the fitted basin model's metric one persists, the best point
        return advice(
            R.GRADIENT_ASCENT,
            (
                f"gradient-ascent: {base}, but one on the data's graph in the metric of the quadratic basin that "
                f"fits the best points (the others are its floor, linked to its walls in normalised coordinates); "
                f"{where}. The GA can stop; a local method finishes the job."
            ),
            [f.best_index],
        )
    if n > max_multistart:
        return advice(
            R.CONTINUE_GA,
            (
                f"continue-ga: {base}: more than {max_multistart} {many} stand out of the noise, a multimodal landscape "
                f"the GA has not resolved; {where}."
            ),
        )
    if n >= 2:
        # the persistent one-sided maxima too, after the interior ones: the values rise there toward a region
        # the data has not sampled, possibly a better peak's slope (design record 0035)
        room = max(0, max_multistart - len(f.persistent))
        sided = [r for r in f.persistent_one_sided if r not in f.persistent][:room]
        starts = list(f.persistent)[:max_multistart] + sided
        side = (
            f", and from {len(sided)} persistent one-sided {one if len(sided) == 1 else many} (the values rise "
            "toward unsampled data there)"
            if sided
            else ""
        )
        return advice(
            R.MULTISTART,
            (
                f"multistart-gradient-ascent: {base}: a few separate {many} stand out of the noise (at most "
                f"{max_multistart}); one local ascent from each{side}; {where}."
            ),
            starts,
        )
    if f.best_kind == "one-sided":
        e = f.direction
        # rule 3 did not apply: either the box leaves room along e*, or the point is near the box but the
        # data does not rise into the face; the ridgeline then ends on the box ("at-bounds")
        dist, spacing = f.box_distance, f.spacing
        near = dist is not None and spacing is not None and dist <= EXPAND_BOUNDS_SPACING_FACTOR * spacing
        box = (
            f"the box is near along e* (distance {_fmt(f.box_distance)} <= {EXPAND_BOUNDS_SPACING_FACTOR:g} x local "
            f"spacing {_fmt(f.spacing)}, normalised units) but the data does not rise into the face"
            if near
            else f"the box leaves room beyond it (distance to the box along e* {_fmt(f.box_distance)} > "
            f"{EXPAND_BOUNDS_SPACING_FACTOR:g} x local spacing {_fmt(f.spacing)}, normalised units)"
        )
        return advice(
            R.RIDGELINE,
            (
                f"ridgeline-extrapolation: {base}; {where}: it is one-sided, on the boundary of the sampled data, "
                f"and {box}: better values probably lie outside the data, along the ridgeline."
            ),
            [f.best_index],
            e,
        )
    if n == 1 and f.best_is_persistent_maximum:
        return advice(
            R.GRADIENT_ASCENT,
            (
                f"gradient-ascent: {base}: one interior {one} stands out of the noise and it is the best point; "
                f"{where}; the smallest eps leaving one {one} is {_fmt(f.eps_single_maximum)}. "
                "The GA can stop; a local method finishes the job."
            ),
            [f.best_index],
        )
    return advice(R.CONTINUE_GA, (f"continue-ga: {base}: no {one} at the best point stands out of the noise; {where}."))


def recommend(
    report: Any,
    *,
    noise_multiple: float = DEFAULT_NOISE_MULTIPLE,
    curve: str = "exact",
    max_multistart: int = DEFAULT_MAX_MULTISTART,
    min_points: int | None = None,
    noise_level: float | None = None,
) -> Advice:
    """Recommend the next method from a topology report.

    Args:
        report: a :class:`~tao_opt.report.TopologyReport` (from :func:`tao_opt.analyze`).
        noise_multiple: c > 0; a maximum persists when it survives at
            ``eps = c * N_L`` (objective units). Default 2.
        curve: ``"exact"`` (default; the graph bound from persistence on the kNN graph) or
            ``"erm"`` (the paper's elastic response model: leaves more maxima).
        max_multistart: most persistent maxima that still get one ascent each
            (integer >= 2, default 5).
        min_points: fewest cleaned points for a verdict (default ``5 (N + 1)``).
        noise_level: a known N_L (objective units, >= 0; 0: noise-free, the
            relative tolerance) used instead of the report's estimate (needed when
            the data cannot estimate it).

    Returns:
        The :class:`Advice` (rules in the module docstring).

    Raises:
        ValueError: ``report`` is not a topology report, or an option out of range; the
            message names the argument and value.
    """
    _check_options(noise_multiple, curve, max_multistart, min_points, noise_level)
    if not all(hasattr(report, a) for a in ("n_points", "n_dims", "maxima", "persistence", "noise", "best_index")):
        raise ValueError(
            f"report must be a TopologyReport (from tao_opt.analyze), got {type(report).__name__} {report!r}"
        )
    facts = landscape_facts(
        report, noise_multiple=noise_multiple, curve=curve, min_points=min_points, noise_level=noise_level
    )
    result = decide(facts, max_multistart=max_multistart)
    logger.debug("recommendation: %s", result.text)
    return result
