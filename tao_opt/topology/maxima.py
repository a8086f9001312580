"""The paper's classification of maxima from data alone (Properties 1 to 3).

``b^m`` is a *local maximum* when, for some ``L >= N + 1``, its ``L`` nearest
neighbours are all lower (Property 1, strict: a tie is not lower), it is a
convex combination of them (Property 2) and their differences ``b^k - b^m``
have rank ``N`` (Property 3). Convexity and rank only improve as ``L`` grows,
so the test is made on the largest maximal neighbourhood. ``L = M - 1`` makes
it the *global* maximum; a point meeting Property 1 only is *one-sided*, with
a unit direction ``e*`` that has every neighbour on its negative side.

Near degeneracy one tolerance decides both the rank and the convexity, in
every dimension: :func:`degeneracy_tol` (relative to the neighbourhood's
size). Convexity is answered by counting sides in 1-D, by angular gaps in 2-D
and by a max-margin LP (HiGHS) above. Definitions, proofs and deviations:
``docs/method.md``.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linprog

from tao_opt.topology.neighbors import Neighborhoods

__all__ = [
    "HullTest",
    "HullCache",
    "MaximaResult",
    "hull_test",
    "classify_maxima",
    "degeneracy_tol",
    "KINDS",
    "TOL_FACTOR",
]

#: Multiple of machine epsilon per row in :func:`degeneracy_tol` (2**24: about 1e-8 for
#: three rows, above the resolution of the LP solver, far below any real spread of data).
TOL_FACTOR = float(2**24)
#: Feasibility tolerances passed to HiGHS, well below :func:`degeneracy_tol`.
_HIGHS_OPTIONS = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}
#: The kinds of maxima, in the report's spelling.
KINDS = ("global", "local", "one-sided")


@dataclass(frozen=True)
class HullTest:
    """Convexity and non-degeneracy of one point against its neighbours.

    Attributes:
        convex: the point is a convex combination of the neighbours (LP feasible).
        rank: rank of the differences ``b^k - b^m``.
        interior: ``convex`` and ``rank == N`` (conditions 2 and 3 of the paper).
        direction: for a non-interior point, a unit vector ``e*`` with
            ``(b^k - b^m) . e* < 0`` for every neighbour when ``convex`` is
            False (outside the hull by more than :func:`degeneracy_tol`: the
            mean outward direction when it separates, else the gap bisector
            in 2-D or the max-margin LP's direction), and the normal of the
            span for a convex but degenerate neighbourhood; ``None`` for an
            interior point.
        margin: ``max_k (b^k - b^m) . e*`` divided by the largest neighbour
            distance (negative when the separation is strict); 0 for interior.
    """

    convex: bool
    rank: int
    interior: bool
    direction: np.ndarray | None
    margin: float


class HullCache:
    """Memo of :func:`hull_test` results, keyed by the geometry they depend on.

    A hull test depends only on the coordinates of the point and of its
    neighbours (not on the objective values), so the key is a BLAKE2 digest of
    those coordinates, in order. Pass one cache to repeated calls of
    :func:`classify_maxima` -- the ERM levels of one analysis, or the
    generations of a monitor whose archive only grows: points whose maximal
    neighbourhood is unchanged are not tested again. Stale entries are never
    wrong, only unused; ``max_entries`` bounds the memory (the oldest entries
    are dropped first).

    Attributes:
        hits, misses: counters, for diagnostics.
    """

    def __init__(self, max_entries: int = 200_000) -> None:
        self.max_entries = max_entries
        self._store: dict[bytes, HullTest] = {}
        self.hits = 0
        self.misses = 0

    @staticmethod
    def key(X: np.ndarray, row: int, neighbors: np.ndarray) -> bytes:
        """Digest of the coordinates of ``X[row]`` and ``X[neighbors]``."""
        h = hashlib.blake2b(digest_size=20)
        h.update(np.ascontiguousarray(X[row]).tobytes())
        h.update(np.ascontiguousarray(X[neighbors]).tobytes())
        return h.digest()

    def get(self, key: bytes) -> HullTest | None:
        found = self._store.get(key)
        if found is None:
            self.misses += 1
        else:
            self.hits += 1
        return found

    def put(self, key: bytes, value: HullTest) -> None:
        if len(self._store) >= self.max_entries:
            self._store.pop(next(iter(self._store)))
        self._store[key] = value

    def __len__(self) -> int:
        return len(self._store)


@dataclass(frozen=True)
class MaximaResult:
    """Maxima of one set of values on a fixed point set.

    Attributes:
        index: rows of the maxima, by decreasing value.
        kind: ``"global"``, ``"local"`` or ``"one-sided"`` per maximum.
        L: largest maximal neighbourhood size per maximum.
        direction: ``e*`` (unit, in the coordinates of ``X``) per one-sided
            maximum, ``None`` for interior ones.
        run_length: ``L`` for every point (``< N + 1`` means not a maximum).
    """

    index: np.ndarray
    kind: tuple[str, ...]
    L: np.ndarray
    direction: tuple[np.ndarray | None, ...]
    run_length: np.ndarray = field(repr=False)

    @property
    def n_interior(self) -> int:
        """Number of global plus local maxima."""
        return sum(k != "one-sided" for k in self.kind)

    @property
    def n_one_sided(self) -> int:
        """Number of one-sided maxima."""
        return sum(k == "one-sided" for k in self.kind)


def classify_maxima(
    X: np.ndarray,
    values: np.ndarray,
    *,
    tie: float = 0.0,
    neighborhoods: Neighborhoods | None = None,
    cache: HullCache | None = None,
) -> MaximaResult:
    """Find and classify the maxima of ``values`` on the points ``X``.

    Args:
        X: points, shape ``(M, N)``, distinct, in the coordinates in which the
            distances are meant; ``M >= N + 2``.
        values: objective values to be maximised, shape ``(M,)``.
        tie: absolute tolerance: a neighbour with value ``>= J^m - tie`` is not
            lower (so a flat plateau has no maxima). tao-opt passes
            ``tie_tol * (max J - min J)``.
        neighborhoods: neighbour lists of ``X`` to reuse (built when omitted).
        cache: a :class:`HullCache` to reuse hull tests across calls.

    Returns:
        A :class:`MaximaResult`.
    """
    nb = Neighborhoods(X) if neighborhoods is None else neighborhoods
    n_points, n_dims = nb.X.shape
    run = nb.run_lengths(values, tie)
    rows = np.flatnonzero(run >= n_dims + 1)
    rows = rows[np.argsort(-values[rows], kind="stable")]
    kinds, dirs = [], []
    for r in rows:
        test = _cached_hull_test(nb.X, int(r), nb.neighbors(int(r))[: run[r]], cache)
        if test.interior:
            kinds.append("global" if run[r] == n_points - 1 else "local")
        else:
            kinds.append("one-sided")
        dirs.append(test.direction)
    return MaximaResult(rows, tuple(kinds), run[rows], tuple(dirs), run)


def degeneracy_tol(n_rows: int, n_dims: int) -> float:
    """The one tolerance of the rank and convexity tests, relative to the neighbourhood's scale.

    ``TOL_FACTOR * machine eps * max(n_rows, n_dims)`` (dimensionless). With the
    differences ``D`` scaled to ``max |D| = 1``: a singular value below ``tol``
    times the largest counts as zero (Property 3), and the point counts as
    outside the hull (Property 2 fails) only when a unit direction ``e`` puts
    every row at ``D_k . e < -tol``. Both tests and every dimension use it, so
    they agree near degeneracy.
    """
    return TOL_FACTOR * float(np.finfo(float).eps) * max(int(n_rows), int(n_dims), 1)


def _cached_hull_test(X: np.ndarray, row: int, neighbors: np.ndarray, cache: HullCache | None) -> HullTest:
    if cache is None:
        return hull_test(_differences(X, row, neighbors))
    key = HullCache.key(X, row, neighbors)
    found = cache.get(key)
    if found is None:
        found = hull_test(_differences(X, row, neighbors))
        cache.put(key, found)
    return found


def _differences(X: np.ndarray, row: int, neighbors: np.ndarray) -> np.ndarray:
    """``X[neighbors] - X[row]``, pre-scaled so that huge coordinates cannot overflow."""
    s = max(float(np.abs(X[neighbors]).max(initial=0.0)), float(np.abs(X[row]).max(initial=0.0)))
    if not np.isfinite(s) or s == 0:
        return X[neighbors] - X[row]
    return X[neighbors] / s - X[row] / s


def hull_test(D: np.ndarray) -> HullTest:
    """Convexity (Property 2) and rank (Property 3) of the origin against the rows of ``D``.

    Args:
        D: differences ``b^k - b^m`` of the neighbours from the point, shape
            ``(L, N)``, ``L >= 1``; any units (the test is scale invariant).

    Returns:
        A :class:`HullTest`; near degeneracy both properties are decided with
        :func:`degeneracy_tol`. A neighbourhood of exact duplicates only
        (``D == 0``) is convex, of rank 0 and not interior.
    """
    D = np.asarray(D, dtype=float)
    n_rows, n_dims = D.shape
    scale = float(np.abs(D).max()) if D.size else 0.0
    if not np.isfinite(scale) or scale == 0:
        e = np.zeros(n_dims)
        e[0] = 1.0
        return HullTest(True, 0, False, e, 0.0)
    D = D / scale  # the tests are scale invariant; HiGHS tolerances are not
    tol = degeneracy_tol(n_rows, n_dims)
    _, sv, vt = np.linalg.svd(D, full_matrices=False)
    rank = int((sv > tol * sv[0]).sum())
    outward = _mean_outward(D, tol)
    if outward is not None:
        return _one_sided(D, rank, outward, convex=False)
    if n_dims == 1:  # no row strictly beyond tol on one side only: rows on both sides
        convex_e = None
    elif n_dims == 2:
        convex_e = _gap_direction(D, tol)
    else:
        convex_e = _max_margin_direction(D, tol, vt[: max(rank, 1)])
    if convex_e is not None:
        return _one_sided(D, rank, convex_e, convex=False)
    if rank == n_dims:
        return HullTest(True, rank, True, None, 0.0)
    return _one_sided(D, rank, _normal_of_span(D), convex=True)


def _gap_direction(D: np.ndarray, tol: float) -> np.ndarray | None:
    """2-D convexity without an LP: the bisector of the widest angular gap, when it separates.

    The origin is outside the hull of the rows exactly when the row directions
    leave an angular gap wider than pi; the bisector ``e`` of that gap is then
    returned if every row has ``D_k . e < -tol`` (else None: convex within the
    tolerance).
    """
    phi = np.sort(np.arctan2(D[:, 1], D[:, 0]))
    gaps = np.diff(np.append(phi, phi[0] + 2 * np.pi))
    widest = int(np.argmax(gaps))
    if gaps[widest] <= np.pi:
        return None
    t = phi[widest] + gaps[widest] / 2
    e = np.array([np.cos(t), np.sin(t)])
    return e if float((D @ e).max()) < -tol else None


def _one_sided(D: np.ndarray, rank: int, e: np.ndarray, *, convex: bool) -> HullTest:
    margin = float((D @ e).max() / np.linalg.norm(D, axis=1).max())
    return HullTest(convex, rank, False, e, margin)


def _mean_outward(D: np.ndarray, tol: float) -> np.ndarray | None:
    """``-mean(D)`` normalised, when every row lies beyond ``tol`` behind it."""
    e = -D.mean(axis=0)
    norm = np.linalg.norm(e)
    if norm == 0:
        return None
    e = e / norm
    return e if float((D @ e).max()) < -tol else None


def _max_margin_direction(D: np.ndarray, tol: float, row_space: np.ndarray) -> np.ndarray | None:
    """Unit ``e`` with every ``D_k . e < -tol``, from the LP ``max t: D e + t <= 0, |e_i| <= 1`` (HiGHS).

    By Farkas' lemma the optimum ``t`` is positive exactly when the origin is
    not a convex combination of the rows; the direction found is kept only
    when its own margin, as a unit vector, exceeds ``tol`` (None otherwise:
    convex within the tolerance, or the LP failed). The LP's ``e`` is first
    projected on ``row_space`` (orthonormal rows spanning the rows of ``D``):
    that leaves ``D e`` unchanged and removes the free components the box
    constraint would otherwise set to +-1.
    """
    n_nb, n_dims = D.shape
    c = np.zeros(n_dims + 1)
    c[-1] = -1.0
    A_ub = np.hstack([D, np.ones((n_nb, 1))])
    bounds = [(-1.0, 1.0)] * n_dims + [(0.0, 1.0)]
    res = linprog(c, A_ub=A_ub, b_ub=np.zeros(n_nb), bounds=bounds, method="highs", options=_HIGHS_OPTIONS)
    if res.status != 0 or res.x is None:
        return None
    e = np.asarray(res.x[:n_dims], dtype=float)
    e = row_space.T @ (row_space @ e)
    norm = float(np.linalg.norm(e))
    if not np.isfinite(norm) or norm == 0:
        return None
    e = e / norm
    return e if float((D @ e).max()) < -tol else None


def _normal_of_span(D: np.ndarray) -> np.ndarray:
    """A unit vector orthogonal to every row of a rank-deficient ``D``."""
    _, _, vt = np.linalg.svd(D, full_matrices=True)
    return vt[-1]
