"""Ridgeline geometry: smoothed values, ridge points in slices, a low-order curve (pure functions on arrays).

All inputs are normalised coordinates and signed values (larger is better).
"""

from __future__ import annotations

import logging
import math

import numpy as np
from scipy.spatial import cKDTree

from tao_opt.topology.erm import default_beta, erm_solve, neighborhood_operator
from tao_opt.topology.neighbors import Neighborhoods

logger = logging.getLogger("tao_opt.topology.ridge")

__all__ = ["knn_smooth", "erm_smooth", "ridge_points", "fit_ridgeline", "ridgeline_at", "ridgeline_tangent"]


def knn_smooth(U: np.ndarray, v: np.ndarray, k: int | None = None) -> np.ndarray:
    """Mean of each point's value over its ``k`` nearest points (itself included; default ``N + 1``)."""
    U = np.asarray(U, dtype=float)
    v = np.asarray(v, dtype=float)
    m, n = U.shape
    k = min(n + 1 if k is None else int(k), m)
    if k <= 1:
        return v.copy()
    _, idx = cKDTree(U).query(U, k=k)
    return v[np.asarray(idx).reshape(m, k)].mean(axis=1)


def erm_smooth(U: np.ndarray, v: np.ndarray, eps: float) -> np.ndarray:
    """The elastic-response-model solution at ``eps`` (the anti-noise-smoothed values, ``|j - v| <= eps``).

    Uses :mod:`tao_opt.topology.erm` (normalised step rule, N + 1 nearest
    neighbours); falls back to :func:`knn_smooth` when ``eps`` is not > 0.
    """
    if not (math.isfinite(eps) and eps > 0):
        return knn_smooth(U, v)
    U = np.asarray(U, dtype=float)
    v = np.asarray(v, dtype=float)
    op = neighborhood_operator(Neighborhoods(U))
    sol = erm_solve(v, float(eps), op, beta=default_beta(float(v.max() - v.min()), v.size))
    return np.asarray(sol.j, dtype=float)


def ridge_points(
    U: np.ndarray,
    values: np.ndarray,
    origin: np.ndarray,
    direction: np.ndarray,
    *,
    n_slices: int,
    t_min: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The best point of each slice of the data along ``direction``.

    The position of a point along the direction is ``t = (u - origin) . e``;
    ``[t_min, max t]`` is cut into ``n_slices`` slices of equal width and the
    point with the largest ``values`` in each non-empty slice is a ridge point.

    Args:
        U: (M, N) points.
        values: (M,) values to pick by (the smoothed values).
        origin: (N,) the origin of t (the best one-sided maximum).
        direction: (N,) the outward direction e* (normalised here).
        n_slices: number of slices (>= 1).
        t_min: start of the sliced range (default ``min t``).

    Returns:
        ``(t, rows)``: the ridge points' positions along e*, increasing, and their rows in ``U``.

    Raises:
        ValueError: ``n_slices < 1`` or a zero direction.
    """
    if n_slices < 1:
        raise ValueError(f"n_slices must be >= 1, got {n_slices!r}")
    e = np.asarray(direction, dtype=float)
    norm = float(np.linalg.norm(e))
    if not norm > 0:
        raise ValueError("direction must be a non-zero vector")
    e = e / norm
    t = (np.asarray(U, dtype=float) - np.asarray(origin, dtype=float)) @ e
    lo = float(t.min()) if t_min is None else float(t_min)
    hi = float(t.max())
    if hi <= lo:
        i = int(np.argmax(values))
        return np.array([t[i]]), np.array([i])
    edges = np.linspace(lo, hi, n_slices + 1)
    which = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, n_slices - 1)
    inside = t >= lo
    ts, rows = [], []
    vals = np.asarray(values, dtype=float)
    for s in range(n_slices):
        members = np.flatnonzero(inside & (which == s))
        if members.size:
            r = int(members[np.argmax(vals[members])])
            ts.append(t[r])
            rows.append(r)
    order = np.argsort(ts, kind="stable")
    return np.asarray(ts)[order], np.asarray(rows, dtype=int)[order]


def fit_ridgeline(t: np.ndarray, P: np.ndarray, degree: int = 2, weights: np.ndarray | None = None) -> np.ndarray:
    """Least-squares polynomial curve ``p(t)`` through the ridge points, one polynomial per coordinate.

    Args:
        t: (K,) positions along e*.
        P: (K, N) ridge points.
        degree: the largest degree; the degree used is ``min(degree, K - 2)``
            (at least 1; 0 for a single point), so the fit keeps residual freedom.
        weights: optional (K,) weights.

    Returns:
        Coefficients, shape ``(d + 1, N)``, highest power first (``numpy.polyval`` order).

    Raises:
        ValueError: shapes that do not match or no point.
    """
    t = np.asarray(t, dtype=float)
    P = np.asarray(P, dtype=float)
    if P.ndim != 2 or t.shape != (P.shape[0],) or P.shape[0] == 0:
        raise ValueError(f"t must be (K,) and P (K, N) with K >= 1, got {t.shape} and {P.shape}")
    k = t.size
    if k == 1 or np.ptp(t) == 0:
        return P.mean(axis=0, keepdims=True)
    d = int(max(1, min(degree, k - 2)))
    # centre and scale t for conditioning, then convert back to plain coefficients
    mu, sd = float(t.mean()), float(t.std()) or 1.0
    s = (t - mu) / sd
    w = None if weights is None else np.sqrt(np.asarray(weights, dtype=float))
    coefs = []
    for j in range(P.shape[1]):
        c = np.polyfit(s, P[:, j], d, w=w)
        # p(s) with s = (t - mu) / sd  ->  coefficients in t
        poly = np.poly1d(c)(np.poly1d([1.0 / sd, -mu / sd]))
        coefs.append(np.pad(poly.coeffs, (d + 1 - poly.coeffs.size, 0)))
    return np.column_stack(coefs)


def ridgeline_at(coefs: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Points of the fitted curve at positions ``t``: shape ``(K, N)`` (``(N,)`` for scalar t)."""
    coefs = np.asarray(coefs, dtype=float)
    tt = np.atleast_1d(np.asarray(t, dtype=float))
    out = np.column_stack([np.polyval(coefs[:, j], tt) for j in range(coefs.shape[1])])
    return out[0] if np.ndim(t) == 0 else out


def ridgeline_tangent(coefs: np.ndarray, t: float) -> np.ndarray:
    """Unit tangent of the curve at ``t`` (zero vector when the curve is a point)."""
    coefs = np.asarray(coefs, dtype=float)
    if coefs.shape[0] == 1:
        return np.zeros(coefs.shape[1])
    d = np.array([np.polyval(np.polyder(coefs[:, j]), t) for j in range(coefs.shape[1])])
    n = float(np.linalg.norm(d))
    return d / n if n > 0 else d
