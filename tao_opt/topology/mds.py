"""Classical (Torgerson) multidimensional scaling, for the paper's proximity map.

Torgerson scaling of a distance matrix ``Delta`` (M x M): double-centre the
squared distances, ``B = -1/2 C Delta^2 C`` with ``C = I - 11^T / M``, and take
the top eigenpairs ``B = V Lambda V^T``; the coordinates are
``V_k Lambda_k^(1/2)``. For non-Euclidean distances ``B`` has negative
eigenvalues: they carry no real coordinates, so they are clipped to 0 (a
component with a non-positive eigenvalue gets zero coordinates) and their
share ``sum |lambda_-| / sum |lambda|`` is reported (0 for Euclidean data).

From coordinates (:func:`classical_mds`) no M x M matrix is formed, for any M:
the distances are Euclidean, so ``B = Xc Xc^T`` for the centred points ``Xc``,
whose non-zero eigenvalues are those of the N x N matrix ``Xc^T Xc`` and whose
eigenvectors are ``Xc v / sqrt(lambda)`` (Gower 1966). The coordinates are then
``Xc V_k``: the result is the exact Torgerson scaling, at cost O(M N^2), so no
landmark approximation is needed. :func:`mds_from_distances` is the general
route for a given (possibly non-Euclidean) distance matrix.

Orientation: eigenvectors have an arbitrary sign; each output axis is flipped
so that its coordinate of largest magnitude is positive (repeatable output).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tao_opt.validation import check_int

__all__ = ["MDSResult", "classical_mds", "mds_from_distances"]


@dataclass(frozen=True, eq=False)
class MDSResult:
    """A classical-MDS map.

    Attributes:
        coords: (M, n_components) coordinates, units of the distances.
        eigenvalues: the top ``n_components`` eigenvalues of ``B`` (clipped at 0).
        explained: share of the positive eigenvalue mass the map keeps
            (1.0 when the data has at most ``n_components`` dimensions).
        negative_fraction: ``sum |negative eigenvalues| / sum |eigenvalues|``
            of ``B``; 0 for Euclidean distances (up to rounding).
        method: ``"gram"`` (from coordinates, N x N) or ``"distances"``.
    """

    coords: np.ndarray
    eigenvalues: np.ndarray
    explained: float
    negative_fraction: float
    method: str

    def to_dict(self) -> dict:
        return {
            "coords": self.coords.tolist(),
            "eigenvalues": self.eigenvalues.tolist(),
            "explained": self.explained,
            "negative_fraction": self.negative_fraction,
            "method": self.method,
        }


def classical_mds(X: np.ndarray, n_components: int = 2) -> MDSResult:
    """Torgerson scaling of the Euclidean distances between the rows of ``X``.

    Args:
        X: (M, N) points, M >= 1 (tao-opt passes normalised coordinates).
        n_components: output dimensions, >= 1. Components beyond the data's
            rank get zero coordinates.

    Returns:
        MDSResult with ``method="gram"``; pairwise distances of ``coords``
        equal those of ``X`` when ``N <= n_components``.

    Raises:
        ValueError: ``X`` not a non-empty 2-D finite array, or ``n_components < 1``.
    """
    X = _check_points(X)
    _check_components(n_components)
    Xc = X - X.mean(axis=0)
    lam, vec = np.linalg.eigh(Xc.T @ Xc)  # ascending
    lam, vec = lam[::-1], vec[:, ::-1]
    negative = _negative_share(lam)  # rounding only: Xc^T Xc is positive semi-definite
    lam = np.clip(lam, 0.0, None)
    k = min(n_components, lam.size)
    coords = np.zeros((X.shape[0], n_components))
    coords[:, :k] = Xc @ vec[:, :k]
    return _result(coords, lam, n_components, negative, "gram")


def mds_from_distances(distances: np.ndarray, n_components: int = 2) -> MDSResult:
    """Torgerson scaling of a given symmetric distance matrix (may be non-Euclidean).

    Args:
        distances: (M, M) symmetric, non-negative, zero diagonal, finite.
        n_components: output dimensions, >= 1.

    Returns:
        MDSResult with ``method="distances"``: negative eigenvalues of ``B``
        are clipped (their axes get zero coordinates) and reported in
        ``negative_fraction``.

    Raises:
        ValueError: not a square symmetric finite non-negative matrix with a
            zero diagonal, or ``n_components < 1``.
    """
    D = _check_distances(distances)
    _check_components(n_components)
    m = D.shape[0]
    sq = D**2
    B = -0.5 * (sq - sq.mean(axis=0)[None, :] - sq.mean(axis=1)[:, None] + sq.mean())
    lam, vec = np.linalg.eigh((B + B.T) / 2)
    lam, vec = lam[::-1], vec[:, ::-1]
    negative = _negative_share(lam)
    lam = np.clip(lam, 0.0, None)
    k = min(n_components, m)
    coords = np.zeros((m, n_components))
    coords[:, :k] = vec[:, :k] * np.sqrt(lam[:k])
    return _result(coords, lam, n_components, negative, "distances")


def _negative_share(lam: np.ndarray) -> float:
    total = float(np.abs(lam).sum())
    return float(-lam[lam < 0].sum() / total) if total > 0 else 0.0


def _result(coords: np.ndarray, lam: np.ndarray, n_components: int, negative: float, method: str) -> MDSResult:
    top = np.zeros(n_components)
    k = min(n_components, lam.size)
    top[:k] = lam[:k]
    positive = float(lam.sum())
    explained = float(top.sum() / positive) if positive > 0 else 1.0
    return MDSResult(_orient(coords), top, explained, negative, method)


def _orient(coords: np.ndarray) -> np.ndarray:
    if coords.shape[0] == 0:
        return coords
    peak = coords[np.abs(coords).argmax(axis=0), np.arange(coords.shape[1])]
    return coords * np.where(peak < 0, -1.0, 1.0)


def _check_points(X: np.ndarray) -> np.ndarray:
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[0] < 1 or X.shape[1] < 1:
        raise ValueError(f"X must be a non-empty (M, N) array, got shape {X.shape}")
    if not np.isfinite(X).all():
        raise ValueError("X must be finite, got NaN or infinite entries")
    return X


def _check_components(n_components: int) -> None:
    check_int("n_components", n_components, minimum=1)


def _check_distances(distances: np.ndarray) -> np.ndarray:
    D = np.asarray(distances, dtype=float)
    if D.ndim != 2 or D.shape[0] != D.shape[1] or D.shape[0] < 1:
        raise ValueError(f"distances must be a square (M, M) matrix, got shape {D.shape}")
    if not np.isfinite(D).all() or (D < 0).any():
        raise ValueError("distances must be finite and >= 0")
    scale = max(float(D.max()), 1.0)
    if not np.allclose(D, D.T, atol=1e-12 * scale) or np.abs(np.diag(D)).max() > 1e-12 * scale:
        raise ValueError("distances must be symmetric with a zero diagonal")
    return D
