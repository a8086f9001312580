"""The paper's classification of maxima from data alone.

Definitions (issue 3, "Maxima"; the rotor-blade TAO paper). Let ``B_L(b^m)`` be
the ``L`` nearest neighbours of ``b^m``, nearest first. ``b^m`` is a *local
maximum* when some L-neighbourhood has

1. maximality: every neighbour's value is below ``J^m``, with ``L >= N + 1``;
2. convexity: ``b^m = sum_k w_k b^k`` with ``w >= 0`` and ``sum w = 1``
   (a linear-programming feasibility problem, solved with HiGHS; in 1-D
   and 2-D the same question is answered exactly without an LP: rows on
   both sides, resp. no angular gap between row directions above pi);
3. non-degeneracy: the differences ``b^k - b^m`` have rank ``N``.

Convexity and rank can only improve when ``L`` grows, so the test is made on
the *largest* maximal neighbourhood ``L`` (the neighbours before the first
one that is not lower). A local maximum with ``L = M - 1`` is the *global*
maximum; a point meeting 1 but not 2 or 3 is *one-sided*, reported with a
unit direction ``e*`` such that every neighbour lies on the negative side of
the hyperplane through ``b^m`` with normal ``e*``.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linprog

from tao_opt.topology.neighbors import Neighborhoods

__all__ = ["HullTest", "HullCache", "MaximaResult", "hull_test", "classify_maxima", "KINDS"]

#: Relative slack on the angle pi in the 2-D convexity test (rounding of arctan2).
_GAP_RTOL = 1e-12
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
            False (strictly outside the hull: found by the mean outward
            direction when it works, else by a max-margin LP), and ``<= 0``
            (all on the hyperplane) for a convex but degenerate neighbourhood;
            ``None`` for an interior point.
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


def _cached_hull_test(X: np.ndarray, row: int, neighbors: np.ndarray, cache: HullCache | None) -> HullTest:
    if cache is None:
        return hull_test(X[neighbors] - X[row])
    key = HullCache.key(X, row, neighbors)
    found = cache.get(key)
    if found is None:
        found = hull_test(X[neighbors] - X[row])
        cache.put(key, found)
    return found


def hull_test(D: np.ndarray) -> HullTest:
    """Convexity (LP) and rank test of the origin against the rows of ``D``.

    Args:
        D: differences ``b^k - b^m`` of the neighbours from the point, shape
            ``(L, N)``, ``L >= 1``.
    """
    scale = float(np.abs(D).max())
    D = D / scale  # the tests are scale invariant; HiGHS tolerances are not
    n_dims = D.shape[1]
    rank = int(np.linalg.matrix_rank(D))
    outward = _mean_outward(D)
    if outward is not None:
        return _one_sided(D, rank, outward, convex=False)
    if n_dims == 1:  # no outward direction: rows on both sides of the point
        return HullTest(True, rank, True, None, 0.0)
    if n_dims == 2:
        return _hull_test_2d(D, rank)
    if _is_convex_combination(D):
        if rank == n_dims:
            return HullTest(True, rank, True, None, 0.0)
        return _one_sided(D, rank, _normal_of_span(D), convex=True)
    return _one_sided(D, rank, _max_margin_direction(D), convex=False)


def _hull_test_2d(D: np.ndarray, rank: int) -> HullTest:
    """The same test in the plane without an LP: the angular gaps of the rows.

    The origin is a convex combination of the rows exactly when no open
    half-plane through it holds them all, i.e. when no angular gap between
    consecutive row directions exceeds pi; otherwise the bisector of the gap
    is a strict ``e*``.
    """
    phi = np.sort(np.arctan2(D[:, 1], D[:, 0]))
    gaps = np.diff(np.append(phi, phi[0] + 2 * np.pi))
    widest = int(np.argmax(gaps))
    if gaps[widest] <= np.pi * (1 + _GAP_RTOL):
        if rank == 2:
            return HullTest(True, rank, True, None, 0.0)
        return _one_sided(D, rank, _normal_of_span(D), convex=True)
    t = phi[widest] + gaps[widest] / 2
    return _one_sided(D, rank, np.array([np.cos(t), np.sin(t)]), convex=False)


def _one_sided(D: np.ndarray, rank: int, e: np.ndarray, *, convex: bool) -> HullTest:
    margin = float((D @ e).max() / np.linalg.norm(D, axis=1).max())
    return HullTest(convex, rank, False, e, margin)


def _mean_outward(D: np.ndarray) -> np.ndarray | None:
    """``-mean(D)`` normalised, when every neighbour is strictly behind it."""
    e = -D.mean(axis=0)
    norm = np.linalg.norm(e)
    if norm == 0:
        return None
    e = e / norm
    return e if bool((D @ e < 0).all()) else None


def _is_convex_combination(D: np.ndarray) -> bool:
    """Feasibility of ``D.T w = 0, sum w = 1, w >= 0`` (HiGHS)."""
    n_nb, n_dims = D.shape
    A_eq = np.vstack([D.T, np.ones((1, n_nb))])
    b_eq = np.zeros(n_dims + 1)
    b_eq[-1] = 1.0
    res = linprog(np.zeros(n_nb), A_eq=A_eq, b_eq=b_eq, bounds=(0, None), method="highs")
    return res.status == 0


def _max_margin_direction(D: np.ndarray) -> np.ndarray:
    """Unit ``e`` maximising ``t`` subject to ``D e + t <= 0``, ``|e_i| <= 1`` (HiGHS).

    Only called when the origin is not a convex combination of the rows, so
    by Farkas' lemma the optimum ``t`` is positive.
    """
    n_nb, n_dims = D.shape
    c = np.zeros(n_dims + 1)
    c[-1] = -1.0
    A_ub = np.hstack([D, np.ones((n_nb, 1))])
    bounds = [(-1.0, 1.0)] * n_dims + [(0.0, 1.0)]
    res = linprog(c, A_ub=A_ub, b_ub=np.zeros(n_nb), bounds=bounds, method="highs")
    e = res.x[:n_dims] if res.status == 0 else -D.mean(axis=0)
    return e / np.linalg.norm(e)


def _normal_of_span(D: np.ndarray) -> np.ndarray:
    """A unit vector orthogonal to every row of a rank-deficient ``D``."""
    _, _, vt = np.linalg.svd(D, full_matrices=True)
    return vt[-1]
