"""Local weighted regression of noisy values around a point (pure functions on arrays).

Used by the gradient stages to estimate a gradient that survives noise: a
weighted least-squares fit of ``y ~ a + g . d (+ sum_i q_i d_i^2)`` with
``d = u - center`` over the points near ``center``, Gaussian weights
``w = exp(-(|d| / scale)^2 / 2)``, and the sandwich covariance of the
coefficients for homoscedastic noise. The noise standard deviation used in the
covariance is the larger of the residual estimate and a floor (the gradient
stages pass ``noise_sd_from_level(N_L)``), so a fit through few points never
looks more certain than the noise allows.

:func:`quadratic_optimum` fits a full quadratic (cross terms included) by least
squares over the nearest points and returns its stationary point when the model
has a maximum there: the model point of the final confirmation (design record 0022).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tao_opt.topology.significance import chi2_quantile

__all__ = ["LocalModel", "local_regression", "noise_sd_from_level", "gradient_is_significant", "quadratic_optimum"]

#: E|e1 - e2| = 2 sigma / sqrt(pi) for two independent N(0, sigma^2) errors: N_L -> sigma.
_MEAN_ABS_DIFF_PER_SD = 2.0 / math.sqrt(math.pi)


def noise_sd_from_level(noise_level: float | None) -> float:
    """Noise standard deviation implied by a noise level N_L (mean |J^m - J^n| of close pairs).

    For Gaussian noise ``N_L = 2 sigma / sqrt(pi)``, so ``sigma = N_L sqrt(pi) / 2``
    (about 0.886 N_L). None or a non-positive level gives 0.
    """
    if noise_level is None or not noise_level > 0:
        return 0.0
    return float(noise_level) / _MEAN_ABS_DIFF_PER_SD


@dataclass(frozen=True)
class LocalModel:
    """A local regression model around ``center`` (coordinates and units of the inputs).

    Attributes:
        center: (N,) the point the model is expanded about.
        value: fitted value at the center.
        value_se: its standard error.
        gradient: (N,) fitted gradient.
        gradient_cov: (N, N) covariance of the gradient.
        curvature: (N,) diagonal quadratic coefficients q_i (None for a linear model).
        curvature_se: their standard errors (None for a linear model).
        sigma: noise standard deviation used for the covariance.
        n_points: points with non-negligible weight in the fit.
        dof: residual degrees of freedom (n_points - coefficients).
        coef_cov: covariance of all coefficients, in the order
            ``(a, g_1..g_N, q_1..q_N)`` (None when not kept).
    """

    center: np.ndarray
    value: float
    value_se: float
    gradient: np.ndarray
    gradient_cov: np.ndarray
    curvature: np.ndarray | None
    curvature_se: np.ndarray | None
    sigma: float
    n_points: int
    dof: int
    coef_cov: np.ndarray | None = None

    @property
    def gradient_se(self) -> np.ndarray:
        """Standard errors of the gradient components."""
        return np.sqrt(np.clip(np.diag(self.gradient_cov), 0.0, None))

    @property
    def wald(self) -> float:
        """Wald statistic ``g^T Cov^-1 g`` of the gradient (inf when Cov is singular and g != 0)."""
        g = self.gradient
        try:
            sol = np.linalg.lstsq(self.gradient_cov, g, rcond=None)[0]
        except np.linalg.LinAlgError:  # pragma: no cover - lstsq rarely fails
            return math.inf
        return float(max(g @ sol, 0.0))

    def predict(self, u: np.ndarray) -> np.ndarray:
        """Model values at ``u`` (shape ``(K, N)`` or ``(N,)``)."""
        d = np.atleast_2d(np.asarray(u, dtype=float)) - self.center
        out = self.value + d @ self.gradient
        if self.curvature is not None:
            out = out + (d * d) @ self.curvature
        return out


def local_regression(
    U: np.ndarray,
    y: np.ndarray,
    center: np.ndarray,
    scale: float,
    *,
    quadratic: bool = False,
    noise_sd: float = 0.0,
    radius: float | None = None,
    min_points: int | None = None,
) -> LocalModel:
    """Weighted least-squares fit of a linear (or diagonal-quadratic) model around ``center``.

    Args:
        U: (M, N) points, normalised coordinates.
        y: (M,) values.
        center: (N,) the expansion point.
        scale: the Gaussian weight scale (same units as ``U``), > 0.
        quadratic: add the diagonal quadratic terms ``q_i d_i^2``.
        noise_sd: floor of the noise standard deviation (units of ``y``).
        radius: only points within this distance enter (default ``3 scale``);
            when fewer than ``min_points`` do, the nearest ``min_points`` enter.
        min_points: default ``2 * coefficients``.

    Returns:
        The :class:`LocalModel`.

    Raises:
        ValueError: ``scale`` not > 0, shapes that do not match, or fewer points
            than coefficients (the message names the argument).
    """
    U = np.asarray(U, dtype=float)
    y = np.asarray(y, dtype=float)
    c = np.asarray(center, dtype=float)
    if U.ndim != 2 or y.shape != (U.shape[0],) or c.shape != (U.shape[1],):
        raise ValueError(f"U must be (M, N), y (M,), center (N,); got {U.shape}, {y.shape}, {c.shape}")
    if not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be a finite number > 0, got {scale!r}")
    m, n = U.shape
    p = 1 + n + (n if quadratic else 0)
    if m < p:
        raise ValueError(f"U holds {m} points, fewer than the {p} coefficients of the model")
    min_points = 2 * p if min_points is None else int(min_points)
    radius = 3.0 * scale if radius is None else float(radius)
    d = U - c
    dist = np.sqrt(np.einsum("ij,ij->i", d, d))
    use = dist <= radius
    if use.sum() < min(min_points, m):
        use = np.zeros(m, dtype=bool)
        use[np.argsort(dist, kind="stable")[: min(min_points, m)]] = True
    d, yy, dist = d[use], y[use], dist[use]
    w = np.exp(-0.5 * (dist / scale) ** 2)
    w = np.maximum(w, 1e-12)
    cols = [np.ones(len(yy)), *d.T]
    if quadratic:
        cols.extend((d * d).T)
    A = np.column_stack(cols)
    sw = np.sqrt(w)
    coef, *_ = np.linalg.lstsq(A * sw[:, None], yy * sw, rcond=None)
    resid = yy - A @ coef
    AtWA = A.T @ (A * w[:, None])
    AtWWA = A.T @ (A * (w * w)[:, None])
    inv = np.linalg.pinv(AtWA)
    n_eff = float(w.sum() ** 2 / (w * w).sum())
    dof = int(len(yy) - p)
    if n_eff > p + 0.5:
        s2 = float((w * resid * resid).sum() / w.sum()) * n_eff / (n_eff - p)
    else:
        s2 = 0.0
    sigma = max(math.sqrt(max(s2, 0.0)), float(noise_sd))
    cov = sigma * sigma * (inv @ AtWWA @ inv)
    g = coef[1 : 1 + n]
    q = coef[1 + n :] if quadratic else None
    qse = np.sqrt(np.clip(np.diag(cov)[1 + n :], 0, None)) if quadratic else None
    return LocalModel(
        center=c.copy(),
        value=float(coef[0]),
        value_se=float(math.sqrt(max(cov[0, 0], 0.0))),
        gradient=g.copy(),
        gradient_cov=cov[1 : 1 + n, 1 : 1 + n].copy(),
        curvature=None if q is None else q.copy(),
        curvature_se=qse,
        sigma=sigma,
        n_points=int(len(yy)),
        dof=dof,
        coef_cov=cov,
    )


def gradient_is_significant(model: LocalModel, level: float = 0.95) -> bool:
    """True when the gradient differs from zero beyond its own uncertainty.

    The Wald statistic ``g^T Cov^-1 g`` is compared with the ``level`` quantile
    of the chi-square distribution with N degrees of freedom (N = dimension).
    """
    n = model.gradient.size
    return model.wald > chi2_quantile(level, n)


#: Points of the full-quadratic fit, per coefficient ((N + 1)(N + 2) / 2 of them): wide enough that the
#: curvature is measured above the noise where a GA concentrates its points (design record 0022).
QUADRATIC_POINTS_PER_COEFFICIENT = 15
#: Above this many coefficients (N > 23) no model is fitted: the least squares cost grows as N^6.
QUADRATIC_MAX_COEFFICIENTS = 300


def quadratic_optimum(
    U: np.ndarray,
    y: np.ndarray,
    center: np.ndarray,
    *,
    points_per_coefficient: int = QUADRATIC_POINTS_PER_COEFFICIENT,
) -> np.ndarray | None:
    """The maximum of a full quadratic least-squares fit around ``center``, or None.

    ``y ~ a + g . d + d^T A d`` with ``d = u - center`` is fitted, unweighted, over
    the ``points_per_coefficient (N + 1)(N + 2) / 2`` points nearest ``center``
    (all of them when there are fewer). The Hessian ``H = A + A^T`` must be
    negative definite (the model has one maximum); its stationary point
    ``center - H^-1 g`` is then returned, its step shortened to the fit's radius
    (the largest distance of a fitted point: no extrapolation past the data) and
    clipped to the unit box; a clipped point that the model puts below the
    center is refused. Values are signed so that larger is better.

    Args:
        U: points, normalised to the unit box, shape ``(M, N)``.
        y: their values (larger is better), shape ``(M,)``.
        center: the point the fit is centred on, shape ``(N,)``.
        points_per_coefficient: fitted points per model coefficient (>= 2).

    Returns:
        The model's maximum, normalised units, shape ``(N,)``; None when fewer
        than 2 points per coefficient are given, the fit is rank-deficient, the
        model has no maximum (a saddle, a minimum, a flat direction, a curvature
        below 1e-9 of the fitted values' spread, all fitted values equal), the clipped point gains
        nothing under the model, or it would
        have more than ``QUADRATIC_MAX_COEFFICIENTS`` coefficients (N > 23).
    """
    U = np.asarray(U, dtype=float)
    y = np.asarray(y, dtype=float)
    c = np.asarray(center, dtype=float)
    n = U.shape[1]
    iu = np.triu_indices(n)
    n_coef = 1 + n + len(iu[0])
    if len(y) < 2 * n_coef or points_per_coefficient < 2 or n_coef > QUADRATIC_MAX_COEFFICIENTS:
        return None
    d = np.sqrt(((U - c) ** 2).sum(axis=1))
    near = np.argsort(d, kind="stable")[: points_per_coefficient * n_coef]
    D = U[near] - c
    F = np.hstack([np.ones((len(near), 1)), D, (D[:, :, None] * D[:, None, :])[:, iu[0], iu[1]]])
    coef, _, rank, _ = np.linalg.lstsq(F, y[near], rcond=None)
    if rank < n_coef or not np.all(np.isfinite(coef)):
        return None
    g = coef[1 : n + 1]
    A = np.zeros((n, n))
    A[iu] = coef[n + 1 :]
    H = A + A.T  # d^2/du_i^2 of a_ii u_i^2 is 2 a_ii; the mixed term a_ij u_i u_j gives H_ij = a_ij
    reach = float(d[near].max())
    spread = float(np.ptp(y[near]))
    # a curvature that changes the model by less than 1e-9 of the values' spread over the fit is round-off
    # (a plane's fit), not a maximum; equal values (a plateau) have none
    if not reach > 0 or not spread > 0 or np.linalg.eigvalsh(H).max() * reach**2 >= -1e-9 * spread:
        return None
    step = -np.linalg.solve(H, g)
    length = float(np.linalg.norm(step))
    if length > reach:
        step *= reach / length
    u = np.clip(c + step, 0.0, 1.0)
    # clipped to a face, the step can lose the ascent it had: no point the model itself puts below the center
    s = u - c
    if float(g @ s + 0.5 * s @ H @ s) <= 0.0:
        return None
    return u
