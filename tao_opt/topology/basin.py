"""Where the decision is made: the noise level near the best point and a single-basin test.

Pure numerics on arrays (normalised coordinates, values ``J`` in the "higher is
better" sense). Two questions about the elite, the best points of the data:

* :func:`local_noise_level`: how noisy are the evaluations *there*? Real noise
  is rarely constant (pre-converged CFD noise scales with the loads), so a
  level averaged over the whole data can be orders of magnitude off where the
  stop and the stage's stencil are decided. From repeated evaluations among the
  elite when there are any, else from the slope-corrected differences of the
  nearest pairs among the points around the best one.
* :func:`quadratic_basin`: do the elite lie in one smooth basin? A quadratic
  model fitted to them must explain their values within the local noise, be
  concave, and have its maximum inside their bounding box. This is the evidence
  a unimodal verdict needs on GA-concentrated data, where a neighbourhood-graph
  count is trivially one. See ``docs/method.md`` ("Local noise" and "Basin test").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from tao_opt.topology.noise import CLOSE_FRACTION, MIN_TREND_PAIRS, corrected_close_pair_level, repeat_noise
from tao_opt.topology.persistence import PersistenceDiagram, knn_graph_edges, superlevel_persistence
from tao_opt.topology.significance import chi2_quantile, f_quantile

__all__ = [
    "LocalNoise",
    "BasinFit",
    "elite_indices",
    "repeat_target_dof",
    "local_noise_level",
    "quadratic_basin",
    "widening_basin",
    "metric_persistence",
    "metric_coordinates",
    "dips_between",
    "model_values",
    "MIN_REPEAT_DOF",
    "BASIN_ALPHA",
    "DETERMINISTIC_FIT_RTOL",
    "REPEATS_NEAR_BEST",
    "REPEATS_AT_BEST",
    "BEST_REPEAT_DOF",
    "PAIRS_NEAR_BEST",
    "LOCAL_METHODS",
]

#: The methods of a level measured near the best point (``LocalNoise.method``).
REPEATS_NEAR_BEST = "repeats near the best"
REPEATS_AT_BEST = "repeats at the best point"
PAIRS_NEAR_BEST = "close pairs near the best"
LOCAL_METHODS = (REPEATS_AT_BEST, REPEATS_NEAR_BEST, PAIRS_NEAR_BEST)
#: Degrees of freedom of the repeats the local level pools, nearest to the best point first; the
#: best point's own repeats alone once they give as many (relative standard error of the standard
#: deviation about ``1 / sqrt(2 nu)``: 32 %). Where the noise grows away from the best point,
#: repeats at its neighbours overstate it there (design record 0019).
BEST_REPEAT_DOF = 5

#: Fewest degrees of freedom (sum of repeats minus one per point) for a level from repeats.
MIN_REPEAT_DOF = 2
#: Significance level of the lack-of-fit test of the basin model against the local noise.
BASIN_ALPHA = 0.01
#: Noise-free data: the basin model fits when its residual rms is below this fraction of the fitted values' range.
DETERMINISTIC_FIT_RTOL = 1e-3
#: Coefficient draws of the location test, and the largest median value the fitted model loses
#: at the drawn maxima, in units of N_L, for the data to have located the maximum.
LOCATE_DRAWS = 64
LOCATE_VALUE = 1.0
#: Widenings of the basin test's elite (factors of its size) where its model is flat within the noise
#: every way, or in some directions without a located maximum (:func:`widening_basin`).
BASIN_WIDENING = (2, 4)
#: Draws of the coefficients' sampling error that bound the curvature noise alone can make.
BEND_DRAWS = 400
#: Smallest curvature of the model's metric, relative to the steepest (flat directions keep a little length).
METRIC_FLOOR = 1e-6
#: Most prominences a history row keeps (largest first), for the record of the metric count.
KEPT_PROMINENCES = 20
#: sqrt(pi) / 2: turns a mean |difference of two evaluations| (N_L) into the noise standard deviation.
LEVEL_TO_SD = math.sqrt(math.pi) / 2.0


@dataclass(frozen=True)
class LocalNoise:
    """The noise level near the best point.

    Attributes:
        level: N_L there (mean ``|difference|`` of two evaluations of one point,
            objective units), 0 when repeats agree exactly, None when the data
            cannot tell.
        method: ``"repeats at the best point"``, ``"repeats near the best"``, ``"exact repeats"``, ``"close pairs near the best"`` or ``"none"``.
        dof: repeats: the sum over repeated points of (evaluations - 1); pairs: the number of pairs.
        deterministic: repeated evaluations exist and all agree exactly.
        n_repeats: evaluations beyond the first of a point, over all the data.
        elite_level, elite_dof: N_L pooled over every repeated point among the elite and its
            neighbours, and its degrees of freedom (None, 0 without 2 of them): the noise where
            the basin model's residuals are, which may exceed the level at the best point.
    """

    level: float | None
    method: str
    dof: int
    deterministic: bool
    n_repeats: int
    elite_level: float | None = None
    elite_dof: int = 0


@dataclass(frozen=True)
class BasinFit:
    """A quadratic model of the elite and whether it shows one smooth basin.

    Attributes:
        n_points: points fitted (the best ones).
        model: ``"full quadratic"`` or ``"diagonal quadratic"``.
        rms: residual root-mean-square with the degrees of freedom removed (objective units).
        noise_sd: the noise standard deviation it is compared with (None: unknown).
        ratio: ``rms / noise_sd`` (inf when the noise is 0 and the fit is not exact).
        concave: the model's Hessian is negative definite.
        optimum_inside: the model's maximum lies in the bounding box of the fitted points.
        optimum: that maximum (normalised coordinates), or None when not concave.
        smooth: the residuals pass the lack-of-fit test (the values are a smooth
            function of the points there, within the noise).
        fits: smooth, concave, the maximum inside and located: one smooth basin.
        located: the data pins the maximum down (its sampling spread is small
            against the fitted points' spread; see :func:`quadratic_basin`).
        slope_chi2: ``g' C^-1 g`` of the model's gradient ``g`` at the best point with
            its sampling covariance ``C`` (chi-square with N degrees of freedom when flat).
        sloped: that gradient is significant at :data:`BASIN_ALPHA`: the values rise
            across the best point, which a one-sided verdict needs.
        flat_dims: eigen-directions of the model's Hessian whose curvature is not beyond
            the sampling error's (:func:`_bend_bound`; 0 without a measured noise level).
            When the strict location test fails and some, not all, are flat, the maximum is
            located over the others and the model must change by at most
            :data:`LOCATE_VALUE` N_L along the flat ones.
        rows: the fitted points' rows (into ``U`` and ``J``), best first.
        center, scale, metric: the model's own metric: a point ``u`` maps to
            ``((u - center) / scale) @ metric``, ``metric = V |lambda|^(1/2)`` with
            ``H = V diag(lambda) V'`` the fitted Hessian (scaled coordinates). A concave
            quadratic is a round bowl there, so a neighbourhood graph links points along an
            ill-conditioned basin's floor, not across its walls (:func:`metric_persistence`).
            None when not fitted.
        coef: the model's coefficients in those scaled coordinates (:func:`model_values`), None when
            not fitted.
    """

    n_points: int
    model: str
    rms: float
    noise_sd: float | None
    ratio: float
    concave: bool
    optimum_inside: bool
    optimum: np.ndarray | None
    smooth: bool
    fits: bool
    located: bool = False
    slope_chi2: float = math.nan
    sloped: bool = False
    flat_dims: int = 0
    rows: tuple[int, ...] = ()
    center: np.ndarray | None = None
    scale: np.ndarray | None = None
    metric: np.ndarray | None = None
    coef: np.ndarray | None = None


def repeat_target_dof(n_dims: int) -> int:
    """Degrees of freedom of the repeats that the local level pools, nearest to the best point
    first (the best point's own first), and that the monitor's replicates of the best point aim
    at: :data:`BEST_REPEAT_DOF` in every dimension (``n_dims`` is accepted for a rule that would
    grow with N). The noise standard deviation from ``nu`` degrees of freedom has a relative
    standard error of about ``1 / sqrt(2 nu)``: 32 % at 5. More degrees of freedom pooled from
    farther points overstate the noise where it grows away from the best point (0019)."""
    return BEST_REPEAT_DOF


def elite_indices(J: np.ndarray, size: int) -> np.ndarray:
    """Rows of the ``size`` largest values of ``J``, best first (ties by row order)."""
    J = np.asarray(J, dtype=float)
    k = max(0, min(int(size), J.size))
    return np.argsort(-J, kind="stable")[:k]


def local_noise_level(
    U: np.ndarray, J: np.ndarray, counts: np.ndarray, spread: np.ndarray, elite: np.ndarray
) -> LocalNoise:
    """N_L near the best point: from repeats among ``elite``, else from pairs around it.

    Args:
        U: (M, N) distinct points, normalised coordinates.
        J: (M,) their mean values (higher is better).
        counts, spread: (M,) evaluations merged into each point and their sample
            standard deviation (as :func:`~tao_opt.topology.duplicates.merge_duplicates` gives).
        elite: rows of the best points, best first.

    Returns:
        A :class:`LocalNoise`. Repeats: the pooled standard deviation s of the
        repeated points among the elite and their neighbours, nearest to the best point first up
        to :func:`repeat_target_dof` degrees of freedom (``"repeats at the best point"`` when the
        best point's own repeats give them), ``N_L = 2 s / sqrt(pi)`` (at least
        :data:`MIN_REPEAT_DOF` degrees of freedom). Pairs: each point of the
        ``2 |elite|`` nearest to the best with its nearest neighbour among them
        when closer than the paper's 0.5 % of the data's extent, slope-corrected as in :func:`~tao_opt.topology.noise.corrected_close_pair_level`
        (at least :data:`~tao_opt.topology.noise.MIN_TREND_PAIRS` pairs).
    """
    U = np.asarray(U, dtype=float)
    J = np.asarray(J, dtype=float)
    counts = np.asarray(counts, dtype=int)
    spread = np.asarray(spread, dtype=float)
    elite = np.asarray(elite, dtype=int)
    repeated = counts > 1
    n_repeats = int((counts[repeated] - 1).sum())
    if n_repeats and not (spread[repeated] > 0).any():
        return LocalNoise(0.0, "exact repeats", n_repeats, True, n_repeats)
    m = U.shape[0]
    if elite.size:
        # the repeated points among the elite and their N + 1 nearest neighbours, chosen by place,
        # not by value: a point whose repeats disagree gets a worse mean and drops out of a
        # value-chosen elite, so pooling the elite's own repeats underestimates the noise
        _, near0 = cKDTree(U).query(U[elite], k=min(m, U.shape[1] + 2))
        near0 = np.unique(np.asarray(near0).ravel())
        e = near0[counts[near0] > 1]
        elite_level, elite_dof = _pooled_level(counts[e], spread[e])
        # nearest to the best point first (its own repeats, when it has some, first), up to the
        # repeats' target: where the noise grows away
        # from the best point, farther repeats would overstate it there
        e = e[np.argsort(np.linalg.norm(U[e] - U[elite[0]], axis=1), kind="stable")]
        cum = np.cumsum(counts[e] - 1)
        e = e[: int(np.searchsorted(cum, repeat_target_dof(U.shape[1]))) + 1]
        level, dof = _pooled_level(counts[e], spread[e])
        if level is not None:
            method = REPEATS_AT_BEST if e.tolist() == [int(elite[0])] else REPEATS_NEAR_BEST
            return LocalNoise(level, method, dof, False, n_repeats, elite_level, elite_dof)
    if elite.size == 0 or m < 3:
        return LocalNoise(None, "none", 0, False, n_repeats)
    k = min(m, max(2 * elite.size, 4 * (U.shape[1] + 1)))
    _, near = cKDTree(U).query(U[elite[0]], k=k)
    near = np.atleast_1d(near)
    V, W = U[near], J[near]
    tree = cKDTree(V)
    _, nn = tree.query(V, k=2)
    pairs = np.unique(np.sort(np.column_stack([np.arange(len(near)), nn[:, 1]]), axis=1), axis=0)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    # close on the scale of the data, as the paper's close pairs (0.5 % of the extent): farther
    # pairs on sparse data differ by the landscape more than by the noise
    extent = float(np.linalg.norm(np.ptp(U, axis=0)))
    d = np.linalg.norm(V[pairs[:, 0]] - V[pairs[:, 1]], axis=1)
    pairs = pairs[d <= CLOSE_FRACTION * extent]
    if len(pairs) < MIN_TREND_PAIRS:
        return LocalNoise(None, "none", int(len(pairs)), False, n_repeats)
    corr = corrected_close_pair_level(V, W, math.inf, tree=tree, pairs=pairs)
    if corr.level is None or not corr.level > 0:
        return LocalNoise(None, "none", int(len(pairs)), False, n_repeats)
    return LocalNoise(float(corr.level), PAIRS_NEAR_BEST, int(len(pairs)), False, n_repeats)


def _pooled_level(counts: np.ndarray, spread: np.ndarray) -> tuple[float | None, int]:
    """N_L of the pooled repeats of these points (:func:`~tao_opt.topology.noise.repeat_noise`) and
    their degrees of freedom; None below :data:`MIN_REPEAT_DOF`."""
    dof = int((counts - 1).sum())
    std = repeat_noise(counts, spread).std if dof >= MIN_REPEAT_DOF else None
    return (None if std is None else std / LEVEL_TO_SD), dof


def _design(D: np.ndarray, full: bool) -> np.ndarray:
    m, n = D.shape
    cols = [np.ones(m), *D.T]
    if full:
        cols.extend(D[:, i] * D[:, j] for i in range(n) for j in range(i, n))
    else:
        cols.extend((D * D).T)
    return np.column_stack(cols)


def _hessians(coefs: np.ndarray, n: int, full: bool) -> np.ndarray:
    """The models' Hessians, (K, N, N), from (K, p) coefficient rows (:func:`_design`'s order:
    the quadratic terms ``d_i d_j``, ``i <= j`` row by row, or ``d_i^2``)."""
    q = np.asarray(coefs, dtype=float)[:, 1 + n :]
    H = np.zeros((q.shape[0], n, n))
    if full:
        iu = np.triu_indices(n)
        H[:, iu[0], iu[1]] = q
        return H + np.transpose(H, (0, 2, 1))  # the diagonal doubled: 2 q_ii; off it, q_ij
    H[:, np.arange(n), np.arange(n)] = 2.0 * q
    return H


def _hessian(coef: np.ndarray, n: int, full: bool) -> np.ndarray:
    return _hessians(coef[None, :], n, full)[0]


def quadratic_basin(
    U: np.ndarray, J: np.ndarray, elite: np.ndarray, noise_level: float | None, noise_dof: int | None = None
) -> BasinFit:
    """Fit a quadratic to the elite and test whether it shows one smooth basin.

    The full quadratic (``(N + 1)(N + 2) / 2`` coefficients) when the elite has
    at least twice as many points, else the diagonal one (``2 N + 1``). The fit
    passes when the model is concave, its maximum lies in the bounding box of
    the elite, and its residual variance is not significantly above the noise's
    (the pure-error lack-of-fit F test at :data:`BASIN_ALPHA` against a level measured with
    ``noise_dof`` degrees of freedom, chi-square for a known level; noise-free data: residual rms at most
    :data:`DETERMINISTIC_FIT_RTOL` of the elite's value range), and the data
    locates it: at the maxima drawn from the coefficients' sampling distribution
    the model loses a median value of at most :data:`LOCATE_VALUE` N_L (under
    noise that drowns the basin's shape, a quadratic "fits within the noise"
    only because the noise is all there is; then the draws are not concave).

    Args:
        U: (M, N) points, normalised coordinates.
        J: (M,) values (higher is better).
        elite: rows of the points to fit, best first.
        noise_level: N_L there (objective units), 0 for noise-free data, None when unknown.
        noise_dof: degrees of freedom of that level (repeats or pairs), None when it is known exactly.

    Returns:
        A :class:`BasinFit` (``fits`` False when there are too few points to fit).
    """
    U = np.asarray(U, dtype=float)
    J = np.asarray(J, dtype=float)
    elite = np.asarray(elite, dtype=int)
    n = U.shape[1]
    p_full = (n + 1) * (n + 2) // 2
    full = elite.size >= 2 * p_full
    p = p_full if full else 2 * n + 1
    name = "full quadratic" if full else "diagonal quadratic"
    noise_sd = None if noise_level is None else float(noise_level) * LEVEL_TO_SD
    if elite.size < p + 2:
        return BasinFit(int(elite.size), name, math.nan, noise_sd, math.nan, False, False, None, False, False, False)

    P, v = U[elite], J[elite]
    center = P[0]
    scale = P.std(axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    D = (P - center) / scale
    A = _design(D, full)
    coef, *_ = np.linalg.lstsq(A, v, rcond=None)
    resid = v - A @ coef
    dof = elite.size - p
    rms = math.sqrt(float(resid @ resid) / dof)
    H = _hessian(coef, n, full)
    lam, V = np.linalg.eigh(H)
    concave = bool(np.all(lam < 0))
    # the model's metric; a direction flatter than 1e-6 of the steepest keeps that floor (no collapse)
    curv = np.abs(lam)
    curv = np.maximum(curv, METRIC_FLOOR * curv.max()) if curv.max() > 0 else np.ones(n)
    metric = V * np.sqrt(curv)
    optimum = None
    inside = False
    d_opt = np.zeros(n)
    if concave:
        d_opt = np.linalg.solve(H, -coef[1 : 1 + n])
        optimum = center + d_opt * scale
        lo, hi = P.min(axis=0), P.max(axis=0)
        inside = bool(np.all(optimum >= lo) and np.all(optimum <= hi))
    # the coefficients' sampling covariance, for the larger of the residual and the noise sd
    sd = max(rms, noise_sd or 0.0)
    cov = sd * sd * np.linalg.pinv(A.T @ A) if sd > 0 else None
    # draws of the coefficients from that distribution and their Hessians, shared by the two location tests;
    # the pseudo-inverse of a Gram matrix is positive semi-definite: points close together (a finite-difference
    # stencil, 1e-7 of the box) only round its null eigenvalues to tiny negatives, which the SVD draws ignore
    draws = (
        None
        if cov is None
        else np.random.default_rng(0).multivariate_normal(
            coef, cov, size=LOCATE_DRAWS, method="svd", check_valid="ignore"
        )
    )
    draw_H = None if draws is None else _hessians(draws, n, full)
    located = concave and inside and _located(draws, draw_H, H, d_opt, n, noise_sd)
    shaped = located  # a maximum located in a model with a shape: concave, or curved where not flat
    flat_dims = 0
    if noise_sd is not None and noise_sd > 0 and cov is not None:
        flat = lam >= -_bend_bound(cov, n, full)
        flat_dims = int(flat.sum())
        if not located and 0 < flat_dims < n and draws is not None and draw_H is not None:
            # a direction whose curvature the data cannot resolve is judged in value, not by the
            # sign of its curvature
            d_flat = _flat_tolerant(coef, draws, draw_H, H, D, n, LOCATE_VALUE * noise_sd / LEVEL_TO_SD, lam, V, flat)
            if d_flat is not None:
                located = inside = shaped = True
                optimum = center + d_flat * scale
    slope_chi2, sloped = _slope(coef, cov, n)
    if noise_sd is None:
        ratio, smooth = math.nan, False
    elif noise_sd == 0:
        span = float(np.ptp(v))
        ratio = 0.0 if rms == 0 else math.inf
        smooth = rms <= DETERMINISTIC_FIT_RTOL * span if span > 0 else True
    else:
        ratio = rms / noise_sd
        if noise_dof is not None and noise_dof > 0:
            smooth = ratio**2 <= f_quantile(1.0 - BASIN_ALPHA, dof, int(noise_dof))
        else:
            smooth = ratio**2 <= chi2_quantile(1.0 - BASIN_ALPHA, dof) / dof
    return BasinFit(
        int(elite.size),
        name,
        rms,
        noise_sd,
        ratio,
        concave,
        inside,
        optimum,
        bool(smooth),
        bool(shaped and smooth),
        bool(located),
        slope_chi2,
        sloped,
        flat_dims,
        tuple(int(r) for r in elite),
        center,
        scale,
        metric,
        coef,
    )


def _slope(coef: np.ndarray, cov: np.ndarray | None, n: int) -> tuple[float, bool]:
    """The model's gradient at the best point (the fit's origin) against its sampling spread.

    ``g' C^-1 g`` with ``C`` the covariance of the linear coefficients (``cov``: of all the
    coefficients, None for an exact noise-free fit); significant above the chi-square quantile
    with N degrees of freedom at :data:`BASIN_ALPHA`. Noise-free exact fits: any gradient."""
    g = coef[1 : 1 + n]
    if cov is None:
        return (math.inf if np.any(g != 0) else 0.0), bool(np.any(g != 0))
    stat = float(g @ np.linalg.pinv(cov[1 : 1 + n, 1 : 1 + n]) @ g)
    return stat, stat > chi2_quantile(1.0 - BASIN_ALPHA, n)


def _located(
    draws: np.ndarray | None,
    draw_H: np.ndarray | None,
    H: np.ndarray,
    d_opt: np.ndarray,
    n: int,
    noise_sd: float | None,
) -> bool:
    """Whether the data pins the model's maximum down: of the ``LOCATE_DRAWS`` coefficient
    ``draws`` from their sampling distribution (noise sd: the larger of the residuals' and the
    given one; None for an exact fit), at least 90 % are concave and the median value the fitted
    model loses at the drawn maxima is at most ``LOCATE_VALUE`` N_L. Along a flat axis the place
    may stay uncertain at little cost in value; under noise that drowns the basin's shape the
    draws are not concave. ``draw_H``: the draws' Hessians (:func:`_hessians`); ``H`` and ``d_opt``:
    the fitted model's Hessian and maximum (scaled coordinates)."""
    if draws is None or draw_H is None:
        return True
    Hs = draw_H
    concave = np.all(np.linalg.eigvalsh(Hs) < 0, axis=1)
    if concave.sum() < 0.9 * LOCATE_DRAWS:
        return False
    if noise_sd is None:
        return False  # no level to judge the lost value against
    if noise_sd == 0.0:
        return True  # noise-free: the exactness of the fit (``smooth``) decides
    optima = np.linalg.solve(Hs[concave], -draws[concave, 1 : 1 + n, None])[..., 0]
    # the value the fitted model loses at the drawn maxima (scaled coordinates, where H lives)
    d = optima - d_opt
    lost = -0.5 * np.einsum("ki,ij,kj->k", d, H, d)
    return float(np.median(lost)) <= LOCATE_VALUE * noise_sd / LEVEL_TO_SD


def _bend_bound(cov: np.ndarray, n: int, full: bool) -> float:
    """The curvature the coefficients' sampling error alone makes in the most curved direction:
    the ``1 - BASIN_ALPHA`` quantile of the largest eigenvalue of the Hessian of :data:`BEND_DRAWS`
    draws of that error. The eigen-directions are picked from the same noisy fit, so a
    per-direction test would pass a noise-made bend for a basin; this bound holds for all
    directions at once."""
    errors = np.random.default_rng(1).multivariate_normal(np.zeros(cov.shape[0]), cov, size=BEND_DRAWS, method="svd")
    Hs = _hessians(errors, n, full)
    return float(np.quantile(np.linalg.eigvalsh(Hs)[:, -1], 1.0 - BASIN_ALPHA))


def _flat_tolerant(
    coef: np.ndarray,
    draws: np.ndarray,
    draw_H: np.ndarray,
    H: np.ndarray,
    D: np.ndarray,
    n: int,
    tol: float,
    lam: np.ndarray,
    V: np.ndarray,
    flat: np.ndarray,
) -> np.ndarray | None:
    """The location test when some directions are flat within the noise (``tol``: N_L, objective units).

    ``draw_H``: the Hessians of the coefficient ``draws`` (:func:`_hessians`). ``lam``, ``V``: the
    Hessian's eigenvalues and eigenvectors; ``flat``: the directions whose
    curvature is not significantly negative (:func:`_bend_bound`). The maximum over the curved directions, with the flat ones held
    at the best point (``D``'s origin), must lie in the elite's bounding box; along each flat
    direction the model must change by at most ``tol`` across the elite's extent; and at
    least 90 % of the drawn coefficients must be concave over the curved directions, their
    maxima there losing a median value of at most ``tol`` in the fitted model. Returns that
    maximum (scaled coordinates), or None when the test fails.
    """
    proj = D @ V
    lo, hi = proj.min(axis=0), proj.max(axis=0)
    g = coef[1 : 1 + n]
    Vc = V[:, ~flat]
    x0 = Vc @ (-(Vc.T @ g) / lam[~flat])
    if not (np.all(x0 >= D.min(axis=0)) and np.all(x0 <= D.max(axis=0))):
        return None
    # along each flat direction through x0 the model may change by at most tol across the elite's
    # extent: a ridge that keeps rising has its top off the data, however flat its curvature
    gt = V[:, flat].T @ (g + H @ x0)
    t0 = V[:, flat].T @ x0
    for gi, li, a, b in zip(gt, lam[flat], lo[flat] - t0, hi[flat] - t0, strict=True):
        ts = [a, b, -gi / li] if li != 0 and a < -gi / li < b else [a, b]
        values = [gi * t + 0.5 * li * t * t for t in ts]
        if max(values) - min(values) > tol:
            return None
    # the drawn models over the curved directions through x0
    Hk = draw_H
    Hc = np.transpose(Vc) @ Hk @ Vc
    concave = np.all(np.linalg.eigvalsh(Hc) < 0, axis=1)
    if concave.sum() < 0.9 * LOCATE_DRAWS:
        return None
    grad = np.einsum("ij,kj->ki", Vc.T, draws[concave, 1 : 1 + n] + Hk[concave] @ x0)
    yk = np.linalg.solve(Hc[concave], -grad[..., None])[..., 0]
    lost = -0.5 * np.einsum("ki,i,ki->k", yk, lam[~flat], yk)
    if float(np.median(lost)) > tol:
        return None
    return x0


def metric_persistence(
    fit: BasinFit, U: np.ndarray, J: np.ndarray, k: int, *, tie: float = 0.0
) -> PersistenceDiagram | None:
    """The superlevel persistence of all the values ``J`` on the ``k``-nearest-neighbour graph of the
    points ``U`` in the fitted model's own metric (``fit.metric``; None when not fitted).

    The data's graph in normalised coordinates links a point on an ill-conditioned basin's floor to
    points on its walls, which are lower by the landscape, not by the noise: each such point is a
    graph maximum of large prominence although the values are one concave bowl within the noise. In
    the model's metric the bowl is round and the graph links points along the floor. The metric is a
    linear map of the whole data, so a valley between two peaks keeps its low points and its peaks
    stay apart (the paper's anti-noise persistence on another graph of the same data; the stability
    bound of :mod:`tao_opt.topology.persistence` holds on any graph).

    Args:
        fit: a :class:`BasinFit` of (a part of) the same data.
        U: (M, N) points, the normalised coordinates the fit was made in.
        J: (M,) values (higher is better).
        k: neighbours per point (``>= N + 1``; capped at M - 1).
        tie: the tie tolerance of the persistence (objective units, as the analysis's).
    """
    Y = metric_coordinates(fit, U)
    if Y is None or Y.shape[0] < 2:
        return None
    edges = knn_graph_edges(Y, max(1, min(int(k), Y.shape[0] - 1)))
    return superlevel_persistence(np.asarray(J, dtype=float), edges, tie=tie)


def metric_coordinates(fit: BasinFit, U: np.ndarray) -> np.ndarray | None:
    """The points ``U`` (normalised coordinates) in the fitted model's own metric (None when not fitted):
    there the model's quadratic part is ``-|y - y*|^2 / 2`` in the values' units."""
    if fit.metric is None or fit.center is None or fit.scale is None:
        return None
    return ((np.asarray(U, dtype=float) - fit.center) / fit.scale) @ fit.metric


def model_values(fit: BasinFit, U: np.ndarray) -> np.ndarray | None:
    """The fitted model's values at the points ``U`` (normalised coordinates; None when not fitted)."""
    if fit.coef is None or fit.center is None or fit.scale is None:
        return None
    D = (np.asarray(U, dtype=float) - fit.center) / fit.scale
    return _design(D, fit.coef.size > 2 * D.shape[1] + 1) @ fit.coef


def dips_between(U: np.ndarray, residuals: np.ndarray, a: int, b: int, depth: float, radius: float) -> bool:
    """Whether the data between points ``a`` and ``b`` falls below the basin model by more than ``depth``.

    ``residuals``: the values less the fitted model's (:func:`model_values`) at the points ``U``
    (normalised coordinates). The points within ``radius`` of the segment from ``a`` to ``b``, in their
    order along it, are tested: two consecutive ones more than ``depth`` (twice eps) below the model are
    a dip that the model, one concave bowl, does not have, so ``a`` and ``b`` are two maxima however a
    neighbourhood graph links them. One low point alone is taken for noise.
    """
    U = np.asarray(U, dtype=float)
    d = U[b] - U[a]
    length2 = float(d @ d)
    if length2 == 0:
        return False
    t = ((U - U[a]) @ d) / length2
    off = U - (U[a] + np.clip(t, 0.0, 1.0)[:, None] * d)
    near = (np.einsum("ij,ij->i", off, off) <= radius * radius) & (t > 0.0) & (t < 1.0)
    near[[a, b]] = False
    low = (np.asarray(residuals, dtype=float)[near] < -depth)[np.argsort(t[near], kind="stable")]
    return bool(np.any(low[1:] & low[:-1]))


def widening_basin(
    U: np.ndarray, J: np.ndarray, size: int, noise_level: float | None, noise_dof: int | None = None
) -> BasinFit:
    """:func:`quadratic_basin` of the ``size`` best points, widened to 2 and 4 times as many where the
    noise hides the basin's curvature in some direction.

    A GA that has converged concentrates its elite where the values differ by less than the
    noise; the basin's shape then shows only on a wider neighbourhood of the best points.

    * Flat within the noise in every direction: refitted on 2 and 4 times as many points while
      that lasts; the last fit is returned. A fit that stays flat every way is no basin: the noise
      drowns the landscape there, and a stop would leave to chance what the GA's further
      selection still gains (measured on the suite's Rosenbrock valley;
      ``docs/design/0014-flat-directions.md``).
    * Flat in some directions, within the noise (``smooth``) but its maximum not located: the
      first wider fit that passes the whole test is returned, else the first fit. An elite packed
      along some directions only leaves their curvature to the sampling error of a model that
      has as many coefficients as in every other direction; the wider fit must itself be smooth,
      shaped and located (``docs/design/0025-widen-when-not-located.md``).
    """
    J = np.asarray(J, dtype=float)
    n = np.shape(U)[1]
    fit = quadratic_basin(U, J, elite_indices(J, size), noise_level, noise_dof)
    if not fit.fits and fit.smooth and 0 < fit.flat_dims < n:
        for factor in BASIN_WIDENING:
            if factor * size > J.size:
                break
            wide = quadratic_basin(U, J, elite_indices(J, factor * size), noise_level, noise_dof)
            if wide.fits:
                return wide
        return fit
    for factor in BASIN_WIDENING:
        if fit.flat_dims < n or factor * size > J.size:
            break
        fit = quadratic_basin(U, J, elite_indices(J, factor * size), noise_level, noise_dof)
    return fit
