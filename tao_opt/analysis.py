"""``tao_opt.analyze``: the topological analysis of evaluated data.

This module validates the input once, normalises and cleans the data, and
orchestrates the pure numerics of :mod:`tao_opt.topology` into a
:class:`~tao_opt.report.TopologyReport`.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import numbers
from typing import Any, Sequence

import numpy as np

from tao_opt.evaluation import MAX_OBJECTIVE_MAGNITUDE
from tao_opt.profile import Profile, settings_for
from tao_opt.report import Maximum, NoiseEstimate, NoiseMultiple, PersistenceCurve, TopologyReport
from tao_opt.space import SearchSpace, as_space
from tao_opt.topology.basin import elite_indices, local_noise_level
from tao_opt.topology.depth import halfspace_depth, project_on
from tao_opt.topology.duplicates import DEFAULT_DUPLICATE_TOL, merge_duplicates
from tao_opt.topology.erm import (
    SOLVERS,
    STEP_RULES,
    ERMCurve,
    erm_persistence,
    erm_solve,
    neighborhood_operator,
)
from tao_opt.topology.maxima import HullCache, MaximaResult, classify_maxima
from tao_opt.topology.mds import classical_mds
from tao_opt.topology.neighbors import NeighborCache, Neighborhoods
from tao_opt.topology.noise import (
    MIN_TREND_PAIRS,
    close_pair_discrepancy,
    corrected_close_pair_level,
    data_diameter,
    repeat_noise,
)
from tao_opt.topology.persistence import PersistenceDiagram, default_graph_k, knn_graph_edges, superlevel_persistence
from tao_opt.validation import is_finite_float

__all__ = ["analyze", "TooFewDistinctPoints", "DEFAULT_TIE_TOL", "DEFAULT_LEVELS", "BOUND_TOL"]

logger = logging.getLogger("tao_opt.analysis")


class TooFewDistinctPoints(ValueError):
    """The data holds fewer than N + 2 distinct points once duplicates are merged (no analysis can run).

    A :class:`ValueError`, so callers that catch that still do; the monitor catches this one and
    records a ``too-sparse`` row (a run of repeated points goes on instead of failing in ``tell``).

    Attributes:
        n_distinct: the number of distinct points once duplicates are merged.
    """

    def __init__(self, message: str, n_distinct: int) -> None:
        super().__init__(message)
        self.n_distinct = int(n_distinct)


#: A neighbour within this fraction of (max y - min y) of a point's value is not lower.
DEFAULT_TIE_TOL = 1e-9
DEFAULT_LEVELS = 50
#: The best point is "on the bounds" when a normalised coordinate is within this of 0 or 1.
BOUND_TOL = 1e-6
#: Noise estimators of :func:`analyze` (``noise_estimator=``).
NOISE_ESTIMATORS = ("close-pairs", "corrected")
#: Where the level decisions use is measured: near the best point (default) or over all the data (the paper's).
NOISE_SCOPES = ("local", "global")
#: The elite the local noise level is measured on: this many times N + 1 best points.
ELITE_PER_DIMENSION = 5
#: Noise-free objective: the level stands for rounding, this fraction of max(|best|, elite value range).
DETERMINISTIC_RTOL = 1e-9


def analyze(
    X: Any,
    y: Any,
    *,
    maximize: bool = True,
    bounds: Any = None,
    normalize: bool = True,
    levels: int | Sequence[float] = DEFAULT_LEVELS,
    noise_multiples: Sequence[float] = (),
    tie_tol: float | None = None,
    duplicate_tol: float = DEFAULT_DUPLICATE_TOL,
    erm_alpha: float | None = None,
    erm_beta: float | None = None,
    erm_max_iter: int | None = None,
    erm_step: str | None = None,
    erm_solver: str | None = None,
    graph_k: int | None = None,
    noise_level: float | None = None,
    noise_estimator: str | None = None,
    noise_scope: str | None = None,
    compute_depth: bool = True,
    compute_mds: bool = True,
    seed: int | np.random.Generator | None = 0,
    hull_cache: HullCache | None = None,
    neighbor_cache: NeighborCache | None = None,
    profile: Profile | str = Profile.DEFAULT,
) -> TopologyReport:
    """Analyse evaluated points: maxima, noise, anti-noise persistence, optimum location.

    Args:
        X: evaluated points, shape ``(M, N)`` (a 1-D array is ``N = 1``), user units.
        y: objective values, shape ``(M,)``.
        maximize: analyse maxima (True) or minima (False: ``-y`` is analysed and
            every value is reported in the user's sign).
        bounds: the search box (``SearchSpace`` or ``(lo, hi)`` pairs). Used to
            normalise and for ``best_on_bounds``; every point must lie inside.
        normalize: take distances in the unit box (by ``bounds``, else by each
            coordinate's data range; a constant coordinate is left unscaled).
            ``False`` keeps raw units, to reproduce published numbers.
        levels: number of eps levels of the persistence grid, from 0 to
            ``(max y - min y) / 2`` (0: no grid), or an explicit sequence of
            eps values >= 0 (objective units; sorted and deduplicated); at most
            :data:`MAX_LEVELS` (10,000) either way.
        noise_multiples: factors ``c > 0``; the four counts are also reported at
            ``eps = c * N_L`` (``report.persistence.at_noise``).
        tie_tol: a neighbour within ``tie_tol * (max y - min y)`` of a point's
            value counts as not lower (so plateaus have no maxima). Default 1e-9.
        duplicate_tol: points closer than this (normalised units; raw units with
            ``normalize=False``) are merged (mean value) before the analysis.
        erm_alpha: ERM step parameter; default 0.5 for ``erm_step="normalized"``
            (must lie in (0, 1]); for ``"paper"`` a bound that keeps every
            point's step factor <= 1/2 (see :mod:`tao_opt.topology.erm`).
        erm_beta: stop the ERM when ``sum |j_n - j_{n-1}| <= erm_beta``
            (objective units); default ``1e-5 * (max y - min y) * sqrt(M)``
            (``"paper"`` profile: ``1e-6 * ...``).
        erm_max_iter: iteration cap per ERM run (1 to 1,000,000); a run that hits it
            is flagged in ``persistence.erm_converged`` and logged as a warning.
        erm_step: ``"normalized"`` (provably convergent, default) or ``"paper"``.
        erm_solver: ``"active-set"`` (default: the fixed point of the
            normalised rule computed directly, then checked with the paper's
            stopping test) or ``"iterate"`` (the plain iteration from
            ``j_0 = J``, finished at the fixed point it approaches); the
            ``"paper"`` rule always iterates and is finished likewise (see
            :func:`tao_opt.topology.erm.erm_solve`).
        graph_k: neighbours per point of the graph of the graph bound
            (``persistence.exact``), ``>= N + 1`` (default ``default_graph_k(N)``).
        noise_level: give ``N_L`` (objective units) instead of estimating it.
        noise_estimator: how the whole-data ``N_L`` is estimated: ``"corrected"``
            (the default profile: the close pairs with the landscape's slope
            over them removed, :func:`tao_opt.topology.noise.corrected_close_pair_level`;
            ``"few close pairs"`` below 10 pairs, a level the rules do not use) or
            ``"close-pairs"`` (the paper's mean ``|J^m - J^n|`` over the pairs
            closer than 0.5 % of the diameter). The paper's figure is always in
            ``noise.close_pair_level``.
        noise_scope: which level decides (``noise.level``): ``"local"`` (the
            default profile: the level near the best point,
            :func:`tao_opt.topology.basin.local_noise_level`, when the data gives
            one; exact repeats make it a noise-free relative tolerance) or
            ``"global"`` (the whole-data level, the paper's). Both levels are in
            ``noise.local_level`` and ``noise.global_level``.
        compute_depth: compute the halfspace depth and barrier vector of the best point.
        compute_mds: compute the 2-D classical MDS proximity map.
        seed: seed or ``numpy.random.Generator`` for the randomised searches
            (diameter sweeps, depth search).
        hull_cache: a :class:`~tao_opt.topology.maxima.HullCache` to reuse the
            convexity/rank tests across calls (a monitor analysing a growing
            archive every generation); a test depends only on the coordinates,
            so reuse never changes the result. Default: a fresh cache.
        neighbor_cache: a :class:`~tao_opt.topology.neighbors.NeighborCache`
            keeping the last call's neighbour lists: when the (cleaned,
            normalised) points extend the last call's, only the new points are
            queried. Default: none.
        profile: ``"default"`` or ``"paper"`` (:mod:`tao_opt.profile`): the
            defaults of ``erm_step``, ``erm_solver``, ``erm_alpha``,
            ``erm_beta``, ``erm_max_iter``, ``noise_estimator`` and
            ``tie_tol`` (None: the profile's value; a value given overrides
            it). The defaults quoted above are the ``"default"`` profile's.

    Returns:
        A :class:`~tao_opt.report.TopologyReport`.

    Raises:
        ValueError: non-numeric, NaN or infinite entries in ``X`` or ``y`` (or numbers too
            large for a float64, such as the int ``10**400``, there or in an option), ragged
            or mismatched shapes, points outside ``bounds``, or a bad option
            (``erm_max_iter`` above 1,000,000 among them); the message names the
            argument and the bad value.
        TooFewDistinctPoints: (a ValueError) fewer than ``N + 2`` distinct points
            once duplicates are merged.
    """
    settings = settings_for(profile)
    tie_tol = settings.tie_tol if tie_tol is None else tie_tol
    erm_step = settings.erm_step if erm_step is None else erm_step
    erm_solver = settings.erm_solver if erm_solver is None else erm_solver
    erm_alpha = settings.erm_alpha if erm_alpha is None else erm_alpha
    erm_max_iter = settings.erm_max_iter if erm_max_iter is None else erm_max_iter
    noise_estimator = settings.noise_estimator if noise_estimator is None else noise_estimator
    noise_scope = settings.noise_scope if noise_scope is None else noise_scope
    X_arr, y_arr = _check_data(X, y)
    _check_flags(maximize=maximize, normalize=normalize, compute_depth=compute_depth, compute_mds=compute_mds)
    y_shift, x_shift = _check_magnitudes(X_arr, y_arr, normalize)
    if y_shift or x_shift:  # huge or tiny magnitudes: analyse exactly rescaled data, report in the user's units
        return _analyze_rescaled(
            X_arr, y_arr, y_shift, x_shift, maximize=maximize, bounds=bounds, normalize=normalize, levels=levels,
            noise_multiples=noise_multiples, tie_tol=tie_tol, duplicate_tol=duplicate_tol, erm_alpha=erm_alpha,
            erm_beta=erm_beta, erm_max_iter=erm_max_iter, erm_step=erm_step, erm_solver=erm_solver,
            graph_k=graph_k, noise_level=noise_level, noise_estimator=noise_estimator, noise_scope=noise_scope,
            profile=profile, compute_depth=compute_depth, compute_mds=compute_mds, seed=seed, hull_cache=hull_cache,
            neighbor_cache=neighbor_cache,
        )  # fmt: skip
    n_dims = X_arr.shape[1]
    space = None if bounds is None else _check_bounds(bounds, X_arr)
    eps_request = _check_levels(levels)
    multiples = _check_multiples(noise_multiples)
    _check_nonneg("tie_tol", tie_tol)
    _check_nonneg("duplicate_tol", duplicate_tol)
    _check_erm(erm_step, erm_alpha, erm_beta, erm_max_iter)
    if erm_solver not in SOLVERS:
        raise ValueError(f"erm_solver must be one of {SOLVERS}, got {erm_solver!r}")
    if graph_k is not None and not (_is_int(graph_k) and graph_k >= n_dims + 1):
        raise ValueError(f"graph_k must be an integer >= N + 1 = {n_dims + 1}, got {graph_k!r}")
    if noise_level is not None:
        _check_nonneg("noise_level", noise_level)
        if noise_level > MAX_OBJECTIVE_MAGNITUDE:
            raise ValueError(
                f"noise_level must be at most {MAX_OBJECTIVE_MAGNITUDE:g} (as objective values), got {noise_level!r}"
            )
    if noise_estimator not in NOISE_ESTIMATORS:
        raise ValueError(f"noise_estimator must be one of {NOISE_ESTIMATORS}, got {noise_estimator!r}")
    if noise_scope not in NOISE_SCOPES:
        raise ValueError(f"noise_scope must be one of {NOISE_SCOPES}, got {noise_scope!r}")
    if hull_cache is not None and not isinstance(hull_cache, HullCache):
        raise ValueError(
            f"hull_cache must be a tao_opt.topology.maxima.HullCache or None, got {type(hull_cache).__name__}"
        )
    if neighbor_cache is not None and not isinstance(neighbor_cache, NeighborCache):
        raise ValueError(
            "neighbor_cache must be a tao_opt.topology.neighbors.NeighborCache or None, "
            f"got {type(neighbor_cache).__name__}"
        )
    if not (seed is None or isinstance(seed, np.random.Generator) or (_is_int(seed) and seed >= 0)):
        raise ValueError(f"seed must be an integer >= 0, a numpy Generator or None, got {seed!r}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)

    to_unit, from_unit = _transform(X_arr, space, normalize)
    merged = merge_duplicates(to_unit(X_arr), y_arr if maximize else -y_arr, tol=duplicate_tol)
    if merged.X.shape[0] < n_dims + 2:
        raise TooFewDistinctPoints(
            f"X must hold at least N + 2 = {n_dims + 2} distinct points in {n_dims} dimensions, "
            f"got {merged.X.shape[0]} (from {X_arr.shape[0]} rows after merging duplicates)",
            n_distinct=merged.X.shape[0],
        )
    return _analyze_clean(
        merged,
        from_unit,
        space,
        maximize=maximize,
        normalize=normalize,
        eps_request=eps_request,
        multiples=multiples,
        tie_tol=float(tie_tol),
        erm=dict(
            step=erm_step,
            alpha=erm_alpha,
            beta=erm_beta,
            max_iter=int(erm_max_iter),
            solver=erm_solver,
            settings=settings,
        ),
        graph_k=graph_k,
        noise_level=noise_level,
        noise_estimator=noise_estimator,
        noise_scope=noise_scope,
        compute_depth=compute_depth,
        compute_mds=compute_mds,
        rng=rng,
        cache=HullCache() if hull_cache is None else hull_cache,
        neighbor_cache=neighbor_cache,
    )


# --------------------------------------------------------------------------- validation


def _is_int(v: Any) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _finite_array(value: Any, name: str) -> np.ndarray:
    try:
        raw = np.asarray(value)
    except ValueError:  # ragged nested sequences
        raise ValueError(f"{name} must be a rectangular array of numbers (rows of one length)") from None
    if np.iscomplexobj(raw):
        raise ValueError(f"{name} must be real numbers, got complex values")
    if raw.dtype == bool:
        raise ValueError(f"{name} must be numbers, got booleans")
    try:
        arr = np.asarray(raw, dtype=float)
    except OverflowError:  # a Python int beyond float64 (10**400)
        raise ValueError(f"{name} must be finite, got a number too large for a float64") from None
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} must be numeric, got {type(value).__name__} that does not convert to floats"
        ) from None
    bad = ~np.isfinite(arr)
    if bad.any():
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name} must be finite, got {arr[where]} at index {where if len(where) > 1 else where[0]}")
    return arr


def _check_data(X: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
    X_arr = _finite_array(X, "X")
    y_arr = _finite_array(y, "y")
    if X_arr.ndim == 1:
        X_arr = X_arr[:, None]
    if X_arr.ndim != 2 or X_arr.shape[1] < 1:
        raise ValueError(f"X must have shape (M, N) with N >= 1, got shape {np.shape(X)}")
    if y_arr.ndim != 1:
        raise ValueError(f"y must be one-dimensional, shape (M,), got shape {np.shape(y)}")
    if y_arr.shape[0] != X_arr.shape[0]:
        raise ValueError(f"X and y must have the same number of rows, got X {X_arr.shape[0]} and y {y_arr.shape[0]}")
    if X_arr.shape[0] == 0:
        raise ValueError(
            f"X and y hold no point: the analysis needs at least N + 2 = {X_arr.shape[1] + 2} distinct points"
        )
    return X_arr, y_arr


def _check_flags(**flags: Any) -> None:
    for name, value in flags.items():
        if not isinstance(value, (bool, np.bool_)):
            raise TypeError(f"{name} must be True or False, got {value!r}")


#: Most ERM iteration steps per level a caller may ask for (the precise profile uses 100,000): bounded time.
MAX_ERM_ITER = 1_000_000
#: Most eps levels of the persistence grid (each costs one sweep of the data: about 2 ms for 30 points).
MAX_LEVELS = 10_000
#: Data whose largest magnitude lies outside ``[2**-RESCALE_EXPONENT, 2**RESCALE_EXPONENT]`` is
#: analysed after an exact power-of-two rescaling (squares and sums of such values overflow or underflow).
RESCALE_EXPONENT = 200


def power_of_two_shift(a: np.ndarray) -> int:
    """``e`` such that ``max |a * 2**-e|`` lies in [0.5, 1), or 0 when ``max |a|`` is moderate (or 0)."""
    top = float(np.max(np.abs(a))) if a.size else 0.0
    if top == 0.0:
        return 0
    exponent = math.frexp(top)[1]
    return exponent if abs(exponent) > RESCALE_EXPONENT else 0


def _check_magnitudes(X: np.ndarray, y: np.ndarray, normalize: bool) -> tuple[int, int]:
    """Refuse data whose ranges overflow float64; return the power-of-two shifts of ``y`` and raw ``X``."""
    if float(y.max()) / 2 - float(y.min()) / 2 > np.finfo(float).max / 2:
        raise ValueError(
            f"y spans more than float64 can hold: max(y) - min(y) overflows "
            f"(max {float(y.max())!r}, min {float(y.min())!r}); shift or scale y"
        )
    halves = X.max(axis=0) / 2 - X.min(axis=0) / 2
    wide = np.flatnonzero(halves > np.finfo(float).max / 2 / math.sqrt(X.shape[1]))
    if wide.size:
        j = int(wide[0])
        raise ValueError(
            f"X column {j} spans more than float64 can hold in distances: max - min = "
            f"{float(X[:, j].max())!r} - {float(X[:, j].min())!r}; shift or scale X"
        )
    return power_of_two_shift(y), (0 if normalize else power_of_two_shift(X))


def _shifted(name: str, value: Any, shift: int) -> np.ndarray:
    """``value * 2**-shift``, exactly (``2**-shift`` itself may not be representable: subnormal data).

    Raises:
        ValueError: the scaled value overflows (``name`` is far too large for the data's scale).
    """
    with np.errstate(over="ignore"):
        out = np.ldexp(np.asarray(value, dtype=float), -shift)
    if not np.all(np.isfinite(out)):
        raise ValueError(
            f"{name} = {value!r} is too large for the data's scale (the data's values are about 2**{shift})"
        )
    return out


def _analyze_rescaled(X: np.ndarray, y: np.ndarray, y_shift: int, x_shift: int, **kw: Any) -> TopologyReport:
    """:func:`analyze` of ``(X 2**-x_shift, y 2**-y_shift)``, figures scaled back to the user's units.

    A power-of-two scaling is exact (no rounding), so maxima, counts and
    neighbourhoods are those of the data; figures in objective units are
    multiplied by ``2**y_shift``, distances (raw coordinates only) by ``2**x_shift``.
    """
    levels = kw["levels"]
    if not _is_int(levels) and not isinstance(levels, (bool, np.bool_, str, bytes)) and np.ndim(levels) == 1:
        kw["levels"] = _shifted("levels", _check_levels(levels), y_shift)
    for name in ("noise_level", "erm_beta"):
        if isinstance(kw[name], numbers.Real) and not isinstance(kw[name], bool):
            kw[name] = float(_shifted(name, kw[name], y_shift))
    user_bounds = kw["bounds"]
    if x_shift:
        if isinstance(kw["duplicate_tol"], numbers.Real) and not isinstance(kw["duplicate_tol"], bool):
            kw["duplicate_tol"] = float(_shifted("duplicate_tol", kw["duplicate_tol"], x_shift))
        if user_bounds is not None:
            user_bounds = _check_bounds(user_bounds, X)
            kw["bounds"] = SearchSpace.from_bounds(
                list(zip(np.ldexp(user_bounds.lower, -x_shift), np.ldexp(user_bounds.upper, -x_shift))),
                names=user_bounds.names,
            )
    inner = analyze(np.ldexp(X, -x_shift), np.ldexp(y, -y_shift), **kw)
    return _unscale_report(inner, y_shift, x_shift, inner.bounds if x_shift == 0 else user_bounds)


def _unscale_report(r: TopologyReport, y_shift: int, x_shift: int, bounds: Any) -> TopologyReport:
    def fy(v: Any) -> Any:
        return None if v is None else np.ldexp(v, y_shift) if isinstance(v, np.ndarray) else math.ldexp(v, y_shift)

    def fx(v: Any) -> Any:
        return None if v is None else np.ldexp(v, x_shift) if isinstance(v, np.ndarray) else math.ldexp(v, x_shift)

    n = r.noise
    noise = dataclasses.replace(
        n, level=fy(n.level), max_discrepancy=fy(n.max_discrepancy), threshold=fx(n.threshold),
        diameter=fx(n.diameter), repeat_level=fy(n.repeat_level), diameter_upper=fx(n.diameter_upper),
        repeat_mean_abs_difference=fy(n.repeat_mean_abs_difference), estimated_level=fy(n.estimated_level),
        close_pair_level=fy(n.close_pair_level), global_level=fy(n.global_level), local_level=fy(n.local_level),
        trend_slope=None if n.trend_slope is None else math.ldexp(n.trend_slope, y_shift - x_shift),
    )  # fmt: skip
    p = r.persistence
    at_noise = {c: dataclasses.replace(m, eps=fy(m.eps)) for c, m in p.at_noise.items()}
    persistence = dataclasses.replace(
        p, eps=fy(p.eps), death_eps=fy(p.death_eps), prominence=fy(p.prominence),
        eps_single_interior_erm=fy(p.eps_single_interior_erm), eps_last_interior_dies_erm=fy(p.eps_last_interior_dies_erm),
        eps_single_interior_exact=fy(p.eps_single_interior_exact),
        eps_last_interior_dies_exact=fy(p.eps_last_interior_dies_exact), at_noise=at_noise,
        death_eps_exact=fy(p.death_eps_exact), erm_beta=fy(p.erm_beta), death_eps_interior=fy(p.death_eps_interior),
    )  # fmt: skip
    maxima = [dataclasses.replace(m, x=fx(m.x), value=fy(m.value)) for m in r.maxima]
    mds, notes = r.mds, r.notes
    if mds is not None and x_shift:
        with np.errstate(over="ignore"):
            eigenvalues = np.ldexp(mds.eigenvalues, 2 * x_shift)  # squared distances
        if np.isfinite(eigenvalues).all():
            mds = dataclasses.replace(mds, coords=fx(mds.coords), eigenvalues=eigenvalues)
        else:
            mds, notes = None, (*notes, "no MDS map: its eigenvalues (squared distances) overflow float64")
    inner_at = r._erm_at
    out = dataclasses.replace(
        r, maxima=maxima, noise=noise, persistence=persistence, X=fx(r.X), y=fy(r.y), spread=fy(r.spread),
        projection=fx(r.projection), mds=mds, bounds=bounds, notes=notes,
        _erm_at=None if inner_at is None else (lambda eps: inner_at(math.ldexp(eps, -y_shift))),
    )  # fmt: skip
    _check_finite_figures(out)
    return out


def _check_finite_figures(r: TopologyReport) -> None:
    checks: dict[str, float | np.ndarray] = {
        "y": r.y,
        "spread": r.spread,
        "noise level": r.noise.level,
        "eps grid": r.persistence.eps,
        "prominence": r.persistence.prominence,
        "diameter": r.noise.diameter,
    }
    for name, value in checks.items():
        if not np.all(np.isfinite(value)):
            raise ValueError(f"the analysis' {name} overflows float64 in the units of X and y; scale the data down")


def _check_bounds(bounds: Any, X: np.ndarray) -> SearchSpace:
    space = as_space(bounds)
    if space.dim != X.shape[1]:
        raise ValueError(f"bounds has {space.dim} parameters but X has {X.shape[1]} columns")
    space.check_points(X, argument="X", inside=True)
    wide = np.flatnonzero(~np.isfinite(space.width))
    if wide.size:
        raise ValueError(
            f"bounds of {space.names[int(wide[0])]!r} span more than float64 can hold "
            f"(upper - lower overflows); shift or scale the parameter"
        )
    return space


def _check_levels(levels: Any) -> int | np.ndarray:
    if isinstance(levels, (bool, np.bool_, str, bytes)) or np.ndim(levels) == 0 and not _is_int(levels):
        raise ValueError(f"levels must be an integer >= 0 or a sequence of eps values, got {levels!r}")
    if _is_int(levels):
        if not 0 <= levels <= MAX_LEVELS:
            raise ValueError(
                f"levels must be an integer in [0, {MAX_LEVELS}] (0 skips the persistence grid), got {levels!r}"
            )
        return int(levels)
    try:
        eps = np.asarray(levels, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"levels must be an integer or a sequence of eps values, got {levels!r}") from None
    if eps.ndim != 1 or not np.isfinite(eps).all() or (eps < 0).any():
        raise ValueError(f"levels as a sequence must hold finite eps values >= 0, got {levels!r}")
    eps = np.unique(eps)
    if eps.size > MAX_LEVELS:
        raise ValueError(f"levels as a sequence must hold at most {MAX_LEVELS} distinct eps values, got {eps.size}")
    return eps


def _check_multiples(multiples: Any) -> tuple[float, ...]:
    if isinstance(multiples, (str, bytes)):
        raise ValueError(f"noise_multiples must be a sequence of numbers, got the string {multiples!r}")
    if np.ndim(multiples) != 1:
        raise ValueError(f"noise_multiples must be a sequence of numbers (e.g. (2.0,)), got {multiples!r}")
    try:
        arr = np.asarray(multiples, dtype=float).ravel()
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"noise_multiples must be a sequence of numbers, got {multiples!r}") from None
    if not np.isfinite(arr).all() or (arr <= 0).any():
        raise ValueError(f"noise_multiples must be finite numbers > 0, got {multiples!r}")
    return tuple(dict.fromkeys(float(c) for c in arr))


def _finite_real(value: Any) -> bool:
    """``value`` is a real number (not a bool) that float64 holds as a finite number (10**400 is not)."""
    return not isinstance(value, bool) and isinstance(value, numbers.Real) and is_finite_float(value)


def _check_nonneg(name: str, value: Any) -> None:
    if not _finite_real(value) or value < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


def _check_erm(step: Any, alpha: Any, beta: Any, max_iter: Any) -> None:
    if step not in STEP_RULES:
        raise ValueError(f"erm_step must be one of {STEP_RULES}, got {step!r}")
    if alpha is not None:
        ok = _finite_real(alpha) and float(alpha) > 0
        if not ok or (step == "normalized" and float(alpha) > 1):
            rng_txt = "in (0, 1]" if step == "normalized" else "> 0"
            raise ValueError(f"erm_alpha must be a number {rng_txt} for erm_step={step!r}, got {alpha!r}")
    if beta is not None and not (_finite_real(beta) and float(beta) > 0):
        raise ValueError(f"erm_beta must be a finite number > 0, got {beta!r}")
    if not (_is_int(max_iter) and 1 <= max_iter <= MAX_ERM_ITER):
        raise ValueError(f"erm_max_iter must be an integer in [1, {MAX_ERM_ITER}], got {max_iter!r}")


def _transform(X: np.ndarray, space: SearchSpace | None, normalize: bool):
    """Maps user units <-> the coordinates distances are taken in."""
    if not normalize:
        return (lambda a: np.array(a, dtype=float)), (lambda u: np.array(u, dtype=float))
    if space is not None:
        return space.normalize, space.denormalize
    lo = X.min(axis=0)
    width = X.max(axis=0) - lo
    width = np.where(width > 0, width, 1.0)
    return (lambda a: (a - lo) / width), (lambda u: lo + u * width)


# --------------------------------------------------------------------------- orchestration


def _analyze_clean(
    merged,
    from_unit,
    space,
    *,
    maximize,
    normalize,
    eps_request,
    multiples,
    tie_tol,
    erm,
    graph_k,
    noise_level,
    noise_estimator,
    noise_scope,
    compute_depth,
    compute_mds,
    rng,
    cache,
    neighbor_cache,
) -> TopologyReport:
    Xn, J = merged.X, merged.y
    n_points, n_dims = Xn.shape
    sign = 1.0 if maximize else -1.0
    value_range = float(J.max() - J.min())
    tie = tie_tol * value_range
    notes: list[str] = []
    if value_range == 0:
        notes.append("the objective is constant: no maxima, noise level 0")

    k = default_graph_k(n_dims) if graph_k is None else int(graph_k)
    base_k = max(n_dims + 1, k)  # one k-d tree query serves all users
    nb = Neighborhoods(Xn, base_k=base_k) if neighbor_cache is None else neighbor_cache.neighborhoods(Xn, base_k)
    base = classify_maxima(Xn, J, tie=tie, neighborhoods=nb, cache=cache)
    X_user = from_unit(Xn)
    maxima = [
        Maximum(int(r), X_user[r].copy(), float(sign * J[r]), k, int(L), d)
        for r, k, L, d in zip(base.index, base.kind, base.L, base.direction)
    ]
    noise = _noise(Xn, J, merged, nb, value_range, noise_level, noise_estimator, rng)
    noise = _local_noise(noise, Xn, J, merged, noise_level, noise_scope)

    beta = erm["beta"] if erm["beta"] is not None else erm["settings"].erm_beta(value_range, n_points)
    eps_grid = np.linspace(0.0, value_range / 2, eps_request) if _is_int(eps_request) else eps_request
    op = neighborhood_operator(nb, step=erm["step"], alpha=erm["alpha"])  # one operator for every ERM solve
    erm_kw = dict(tie=tie, beta=beta, max_iter=erm["max_iter"], cache=cache, solver=erm["solver"], operator=op)
    curve = erm_persistence(J, eps_grid, nb, **erm_kw)
    diagram = superlevel_persistence(J, knn_graph_edges(Xn, k, tree=nb.tree, neighbors=nb.base_idx), tie=tie)
    persistence = _persistence(base, curve, diagram, J, nb, noise.level, multiples, erm_kw, k, erm)

    best = int(np.argmax(J))
    best_kind = next((m.kind for m in maxima if m.index == best), None)
    depth_fields = _depth(Xn, best, rng) if compute_depth else (None, None, None, None)
    mds = classical_mds(Xn, 2) if compute_mds else None
    if noise.note:
        logger.info("noise: %s", noise.note)

    def erm_at(eps: float) -> list[int]:
        sol = erm_solve(J, eps, op, beta=beta, max_iter=erm["max_iter"], solver=erm["solver"])
        return classify_maxima(Xn, sol.j, tie=tie, neighborhoods=nb, cache=cache).index.tolist()

    return TopologyReport(
        maxima=maxima,
        noise=noise,
        persistence=persistence,
        best_index=best,
        best_is_interior=best_kind in ("global", "local"),
        best_kind=best_kind,
        best_on_bounds=_on_bounds(X_user[best], space),
        depth=depth_fields[0],
        depth_exact=depth_fields[1],
        barrier_vector=depth_fields[2],
        projection=depth_fields[3],
        mds=mds,
        X=X_user,
        y=sign * J,
        counts=merged.counts,
        spread=merged.spread,
        n_points=n_points,
        n_dims=n_dims,
        maximize=bool(maximize),
        bounds=space,
        normalized=bool(normalize),
        tie_tol=tie_tol,
        notes=tuple(notes),
        _erm_at=erm_at,
    )


def noise_free_tolerance(J: np.ndarray, n_dims: int) -> float:
    """N_L of a noise-free objective (the role of pycma's ``tolfun``): ``DETERMINISTIC_RTOL``
    times the larger of the best value's magnitude and the elite's value range (``J``: the
    values, higher is better; the elite: the ``5 (N + 1)`` best; scale 1 without values)."""
    J = np.asarray(J, dtype=float)
    elite = J[elite_indices(J, ELITE_PER_DIMENSION * (int(n_dims) + 1))]
    if elite.size == 0:
        return DETERMINISTIC_RTOL
    return DETERMINISTIC_RTOL * max(abs(float(elite[0])), float(np.ptp(elite)), np.finfo(float).tiny)


def _local_noise(noise: NoiseEstimate, Xn, J, merged, noise_level, scope: str) -> NoiseEstimate:
    """Add the level near the best point and, with ``scope="local"``, decide with it.

    The level decisions use (``level``, named by ``method``): the user's; else, with the
    local scope, the noise-free tolerance when repeats agree exactly, the local level when
    the data gives one, else the whole-data level.
    """
    local = local_noise_level(
        Xn, J, merged.counts, merged.spread, elite_indices(J, ELITE_PER_DIMENSION * (Xn.shape[1] + 1))
    )
    fields: dict[str, Any] = dict(
        global_level=noise.level,
        global_method=noise.method,
        local_level=local.level,
        local_method=local.method,
        local_dof=local.dof,
        elite_level=local.elite_level,
        elite_dof=local.elite_dof,
        deterministic=local.deterministic and noise_level is None,
    )
    if noise_level is None and scope == "local":
        if local.deterministic:
            fields.update(
                level=noise_free_tolerance(J, Xn.shape[1]), method="noise-free (exact repeats): relative tolerance"
            )
        elif local.level is not None and local.level > 0:
            fields.update(level=float(local.level), method=local.method)
    elif noise_level is not None and float(noise_level) == 0.0:
        fields.update(
            level=noise_free_tolerance(J, Xn.shape[1]),
            method="noise-free (user): relative tolerance",
            deterministic=True,
        )
    return dataclasses.replace(noise, **fields)


def _noise(Xn, J, merged, nb, value_range, noise_level, estimator, rng) -> NoiseEstimate:
    diameter = data_diameter(Xn, rng=rng)
    close = close_pair_discrepancy(Xn, J, diameter.value, tree=nb.tree, nearest=(nb.base_dist[:, 0], nb.base_idx[:, 0]))
    repeats = repeat_noise(merged.counts, merged.spread)
    notes = []
    if close.method == "nearest pairs":
        notes.append(
            f"no pair of points is closer than 0.5% of the diameter ({0.005 * diameter.value:.3g}); "
            f"N_L uses the {close.n_pairs} closest nearest-neighbour pairs (up to distance {close.threshold:.3g})"
        )
    if not diameter.exact:
        notes.append(
            f"diameter {diameter.value:.6g} is a lower bound ({diameter.method}; upper bound {diameter.upper:.6g})"
        )
    if value_range == 0:
        notes.append("constant objective: noise level 0")
    level, method = close.level, close.method
    trend_p = trend_slope = None
    if estimator == "corrected" and close.method == "close pairs":
        corr = corrected_close_pair_level(Xn, J, diameter.value, tree=nb.tree, pairs=close.pairs)
        trend_p, trend_slope = corr.trend_p_value, corr.trend_slope
        if corr.level is None or not corr.level > 0:
            method = "few close pairs"
            notes.append(
                f"only {corr.n_pairs} close pairs (fewer than {MIN_TREND_PAIRS}): noise cannot be told from "
                "the landscape's slope over them; no noise level from the data"
            )
        else:
            level, method = corr.level, "corrected close pairs"
            if corr.trend:
                notes.append(
                    f"the slope-corrected |J^m - J^n| still rises with the pair distance (Kendall p = "
                    f"{corr.trend_p_value:.2g}): N_L is its value at distance 0, {corr.level:.4g} (the mean "
                    f"over the pairs: {corr.close_pair_level:.4g})"
                )
    estimated = level
    if noise_level is not None:
        level, method = float(noise_level), "user"
    percent = 100.0 * close.max_discrepancy / value_range if value_range > 0 else 0.0
    return NoiseEstimate(
        level=level,
        max_discrepancy=close.max_discrepancy,
        max_discrepancy_percent=percent,
        n_pairs=close.n_pairs,
        threshold=close.threshold,
        diameter=diameter.value,
        method=method,
        repeat_level=repeats.std,
        note="; ".join(notes),
        repeat_mean_abs_difference=repeats.mean_abs_difference,
        n_repeated=repeats.n_repeated,
        estimated_level=estimated,
        diameter_exact=diameter.exact,
        diameter_upper=diameter.upper,
        diameter_method=diameter.method,
        estimator=estimator,
        close_pair_level=close.level,
        trend_p_value=trend_p,
        trend_slope=trend_slope,
    )


def _persistence(
    base: MaximaResult,
    curve: ERMCurve,
    diagram: PersistenceDiagram,
    J,
    nb,
    noise_level,
    multiples,
    erm_kw,
    graph_k,
    erm,
) -> PersistenceCurve:
    interior_rows = {int(r) for r, k in zip(base.index, base.kind) if k != "one-sided"}
    peak_interior = np.array([int(p) in interior_rows for p in diagram.peaks], dtype=bool)
    eps = curve.eps
    exact = _exact_counts(diagram.prominence, eps)
    exact_interior = _exact_counts(diagram.prominence[peak_interior], eps)
    prominence_of = dict(zip(diagram.peaks.tolist(), diagram.prominence.tolist()))
    death_exact = np.array([prominence_of.get(int(r), np.nan) / 2 for r in base.index])
    if not curve.converged.all():
        logger.warning(
            "the ERM did not converge at %d of %d levels (flagged in persistence.erm_converged)",
            int((~curve.converged).sum()),
            eps.size,
        )
    at_noise = {}
    if multiples:
        noise_curve = erm_persistence(J, np.array([c * noise_level for c in multiples]), nb, **erm_kw)
        for i, c in enumerate(multiples):
            e = float(noise_curve.eps[i])
            alive = diagram.prominence > 2 * e
            level = noise_curve.maxima[i]
            base_rows = set(base.index.tolist())
            at_noise[c] = NoiseMultiple(
                multiple=c,
                eps=e,
                erm_interior=int(noise_curve.n_interior[i]),
                erm_one_sided=int(noise_curve.n_one_sided[i]),
                exact=int(alive.sum()),
                exact_interior=int((alive & peak_interior).sum()),
                erm_converged=bool(noise_curve.converged[i]),
                persistent_erm=tuple(int(r) for r in level.index if int(r) in base_rows),
                persistent_exact=tuple(int(r) for r in diagram.peaks[alive]),
            )
    return PersistenceCurve(
        eps=eps,
        erm_interior=curve.n_interior,
        erm_one_sided=curve.n_one_sided,
        exact=exact,
        exact_interior=exact_interior,
        erm_converged=curve.converged,
        death_eps=curve.death_eps(base.index),
        prominence=diagram.prominence,
        eps_single_interior_erm=curve.first_eps(curve.n_interior, 1),
        eps_last_interior_dies_erm=_first_zero_after_some(eps, curve.n_interior),
        eps_single_interior_exact=curve.first_eps(exact_interior, 1),
        eps_last_interior_dies_exact=_first_zero_after_some(eps, exact_interior),
        at_noise=at_noise,
        peaks=diagram.peaks,
        death_eps_exact=death_exact,
        erm_iterations=curve.n_iter,
        graph_k=graph_k,
        erm_step=erm["step"],
        erm_alpha=erm["alpha"],
        erm_beta=erm_kw["beta"],
        erm_max_iter=erm["max_iter"],
        death_eps_interior=curve.death_eps(base.index, interior_only=True),
        erm_solver=erm["solver"],
        profile=erm["settings"].profile.value,
    )


def _exact_counts(prominence: np.ndarray, eps: np.ndarray) -> np.ndarray:
    # #{p > 2 eps} for every eps at once
    return (prominence[None, :] > 2 * eps[:, None]).sum(axis=1).astype(int)


def _first_zero_after_some(eps: np.ndarray, counts: np.ndarray) -> float | None:
    """Smallest eps with no interior maximum left, after at least one level had some."""
    had = np.flatnonzero(counts > 0)
    if had.size == 0:
        return None
    zero = np.flatnonzero((counts == 0) & (np.arange(counts.size) > had[0]))
    return float(eps[zero[0]]) if zero.size else None


def _on_bounds(x_best: np.ndarray, space: SearchSpace | None) -> bool | None:
    if space is None:
        return None
    u = space.normalize(x_best)
    return bool(((u <= BOUND_TOL) | (u >= 1 - BOUND_TOL)).any())


def _depth(Xn: np.ndarray, best: int, rng: np.random.Generator):
    res = halfspace_depth(Xn, best, rng=rng)
    return int(res.depth), bool(res.exact), np.asarray(res.normal), project_on(Xn, best, res.normal)
