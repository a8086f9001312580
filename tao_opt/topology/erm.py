"""The elastic response model (ERM) and its persistence curve.

The paper's iteration: from ``j_0 = J`` move each ``j^m`` by
``alpha / (N + 1) * sum_k (j^k - j^m) / ||b^k - b^m||`` over its ``N + 1``
nearest neighbours, clip to ``[J^m - eps, J^m + eps]``, stop when
``sum_m |j_n^m - j_{n-1}^m| <= beta``; the maxima of ``j`` over a grid of eps
give the persistence curve. ``step="paper"`` is that rule as printed;
``step="normalized"`` (default) uses per-point normalised weights on the
symmetrised neighbour graph and a Krasnosel'skii-Mann relaxation, which
converges on every data set. The two rules have *different* fixed points
(symmetrising the graph changes the equations). The normalised fixed point
minimises a graph Dirichlet energy over the band and is computed by a
primal-dual active-set solver. Every solve works on values rescaled to
``[-1, 1]``, floors zero distances and bounds its work (rounds, CG steps,
iterations), so it finishes on any finite input. Derivations and the
measured behaviour: ``docs/method.md``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csc_matrix, csr_matrix, diags
from scipy.sparse.linalg import cg, lsqr, splu
from scipy.spatial import cKDTree

from tao_opt.topology.maxima import HullCache, MaximaResult, classify_maxima
from tao_opt.topology.neighbors import Neighborhoods
from tao_opt.topology.persistence import knn_graph_edges

__all__ = [
    "ERMOperator",
    "ERMSolution",
    "ERMCurve",
    "erm_operator",
    "erm_solve",
    "erm_solve_many",
    "erm_persistence",
    "neighborhood_operator",
    "default_beta",
    "STEP_RULES",
    "SOLVERS",
    "DEFAULT_ALPHA",
    "DEFAULT_MAX_ITER",
]

logger = logging.getLogger("tao_opt.topology.erm")

STEP_RULES = ("normalized", "paper")
#: ``"active-set"``: the fixed point of the normalised rule by an active-set
#: solver, then the paper's stopping test; ``"iterate"``: plain iteration from ``j_0 = J``,
#: finished at the fixed point it approaches (see :func:`erm_solve`).
SOLVERS = ("active-set", "iterate")
_MAX_ROUNDS = 60
_CG_RTOL = 1e-10
_CG_MAXITER = 5000
_DIRECT_MAX_DIMS = 2
#: Free systems up to this size are factorised directly in any dimension (cheap, no CG stall).
_DIRECT_MAX_SIZE = 500
#: Up to this many points the iteration and the active-set solver work on dense matrices.
_DENSE_MAX_SIZE = 200
#: Distances are floored at this fraction of the median positive neighbour distance
#: (exact duplicates get a large finite weight: their j are tied together).
_DISTANCE_FLOOR = 1e-9
DEFAULT_ALPHA = 0.5
DEFAULT_MAX_ITER = 5000
#: Default beta = this times (max J - min J) times sqrt(M): a mean change per point of
#: about 1e-7 of the range per step for M = 10,000.
BETA_FACTOR = 1e-5


def default_beta(values_range: float, n_points: int) -> float:
    """Default stopping threshold ``beta`` on ``sum |j_n - j_{n-1}|``, objective units."""
    return BETA_FACTOR * values_range * np.sqrt(n_points)


@dataclass(frozen=True)
class ERMOperator:
    """The neighbour weights of one ERM.

    Attributes:
        weights: sparse ``(M, M)`` CSR matrix with ``N + 1`` (``"paper"``) or
            more (``"normalized"``: symmetrised graph) entries per row:
            normalised weights (rows sum to 1) for ``"normalized"``,
            ``alpha / ((N + 1) d_mk)`` for ``"paper"``.
        row_sum: per-row sum of ``weights``.
        step: the step rule.
        alpha: the step parameter.
        adjacency: ``"normalized"`` only: the symmetric inverse-distance
            matrix ``A`` with ``weights = D^-1 A`` (``D`` its row sums), from
            which the active-set solver builds the graph Laplacian ``D - A``.
    """

    weights: csr_matrix
    row_sum: np.ndarray
    step: str
    alpha: float
    adjacency: csr_matrix | None = None
    n_dims: int = 0


def erm_operator(
    X: np.ndarray,
    dist: np.ndarray,
    idx: np.ndarray,
    *,
    step: str = "normalized",
    alpha: float | None = None,
    tree: cKDTree | None = None,
) -> ERMOperator:
    """Build the ERM weights.

    Args:
        X: points, shape ``(M, N)``.
        dist, idx: the ``N + 1`` nearest neighbours of each point (distances and
            indices, shape ``(M, N + 1)``, nearest first).
        step: ``"normalized"`` or ``"paper"`` (see the module docstring).
        alpha: step parameter (defaults in the module docstring).
        tree: a ``cKDTree`` of ``X`` to reuse when joining graph components.
    """
    m, n_nb = idx.shape
    if step == "normalized":
        edges = knn_graph_edges(X, n_nb, tree=tree, neighbors=idx)
        d = _floored(np.linalg.norm(X[edges[:, 0]] - X[edges[:, 1]], axis=1))
        rows = np.concatenate([edges[:, 0], edges[:, 1]])
        cols = np.concatenate([edges[:, 1], edges[:, 0]])
        inv = np.concatenate([1.0 / d, 1.0 / d])
        adjacency = csr_matrix((inv, (rows, cols)), shape=(m, m))
        w = csr_matrix(adjacency.multiply(1.0 / np.asarray(adjacency.sum(axis=1)).ravel()[:, None]))
        return ERMOperator(w, np.ones(m), step, DEFAULT_ALPHA if alpha is None else float(alpha), adjacency, X.shape[1])
    inv = 1.0 / _floored(np.asarray(dist, dtype=float))
    if alpha is None:
        alpha = n_nb / (2.0 * float(inv.sum(axis=1).max()))
    coef = alpha / n_nb * inv
    w = csr_matrix((coef.ravel(), (np.repeat(np.arange(m), n_nb), idx.ravel())), shape=(m, m))
    return ERMOperator(w, coef.sum(axis=1), step, float(alpha))


def _floored(d: np.ndarray) -> np.ndarray:
    """Distances with zeros (exact duplicates) raised to a small positive floor and overflow capped."""
    ok = np.isfinite(d) & (d > 0)
    if not ok.any():
        return np.ones_like(d)
    floor = _DISTANCE_FLOOR * float(np.median(d[ok]))
    return np.where(np.isfinite(d), np.maximum(d, floor), float(d[ok].max()))


@dataclass(frozen=True)
class ERMSolution:
    """Result of :func:`erm_solve`.

    Attributes:
        j: perturbed values, ``|j - J| <= eps``.
        eps: the band half-width.
        n_iter: iterations made.
        converged: ``sum |j_n - j_{n-1}| <= beta`` was reached before the cap.
        residual: the last ``sum |j_n - j_{n-1}|``.
    """

    j: np.ndarray
    eps: float
    n_iter: int
    converged: bool
    residual: float


def erm_solve(
    J: np.ndarray,
    eps: float,
    op: ERMOperator,
    *,
    beta: float,
    max_iter: int = DEFAULT_MAX_ITER,
    solver: str = "active-set",
    start: np.ndarray | None = None,
    finish: bool = True,
) -> ERMSolution:
    """Solve the ERM in the band ``[J - eps, J + eps]``.

    Args:
        J: the data values, shape ``(M,)``, finite.
        eps: band half-width, objective units, >= 0.
        op: the operator from :func:`erm_operator`.
        beta: the paper's stopping test ``sum |j_n - j_{n-1}| <= beta`` (objective units).
        max_iter: cap on the iteration steps; hitting it sets ``converged=False``.
        solver: ``"active-set"`` (default) or ``"iterate"``. For the normalised
            rule both return its unique fixed point: the active-set solver
            from ``start``; ``"iterate"`` runs the plain iteration from
            ``j_0 = J`` until the paper's test holds (or the cap), then
            finishes with active-set rounds started from that iterate (the
            unfinished iterate stops far from the fixed point, see
            ``docs/method.md``). The paper's rule always iterates from ``J``
            (it has no active-set solver), then is finished likewise.
        start: initial guess for the active-set solver; changes the work, not the result.
        finish: finish a plain iteration at the fixed point (default). For the
            paper's rule the finish solves the fixed-point equations with the
            iterate's pinned points, keeping the solution nearest the iterate
            (the rule's fixed points need not be unique), and is kept only
            when one printed step then moves ``j`` less than before. ``False``:
            the printed iteration and test alone.

    Returns:
        An :class:`ERMSolution`; ``converged`` means the paper's test held at
        the returned ``j`` before the cap (a non-finite step also ends the run,
        unconverged). The values are rescaled to ``[-1, 1]`` inside, so huge
        magnitudes do not overflow.
    """
    if solver == "active-set" and op.adjacency is not None and eps > 0:
        scaled = _Scaled(J)
        if scaled.constant:
            return ERMSolution(np.asarray(J, dtype=float).copy(), float(eps), 0, True, 0.0)
        u, e_s, b_s = scaled.u, float(eps) / scaled.half, float(beta) / scaled.half
        guess = u if start is None else scaled.to_unit(np.asarray(start, dtype=float))
        j, rounds = _active_set(u, u - e_s, u + e_s, op, guess)
        j, n, ok, res = _iterate(j[:, None], (u - e_s)[:, None], (u + e_s)[:, None], op, beta=b_s, max_iter=max_iter)
        return scaled.solution(j[:, 0], float(eps), rounds + int(n[0]), bool(ok[0]), float(res[0]), beta)
    return erm_solve_many(
        J, np.array([eps], dtype=float), op, beta=beta, max_iter=max_iter, solver=solver, finish=finish
    )[0]


def erm_solve_many(
    J: np.ndarray,
    eps: np.ndarray,
    op: ERMOperator,
    *,
    beta: float,
    max_iter: int = DEFAULT_MAX_ITER,
    solver: str = "active-set",
    finish: bool = True,
) -> list[ERMSolution]:
    """:func:`erm_solve` at several eps at once (same arguments; ``eps`` a 1-D array).

    The active-set solver goes through the levels in order, each started from
    the previous solution. The plain iteration runs all levels together (one
    sparse product per step for all of them, each level stopping at its own
    test), which is what makes the paper's rule affordable run to its fixed
    point.
    """
    J = np.asarray(J, dtype=float)
    eps = np.asarray(eps, dtype=float).ravel()
    scaled = _Scaled(J)
    out: list[ERMSolution | None] = [None] * eps.size
    for i, e in enumerate(eps):
        if e == 0 or scaled.constant:
            out[i] = ERMSolution(J.copy(), float(e), 0, True, 0.0)
    todo = [i for i in range(eps.size) if out[i] is None]
    if not todo:
        return out  # type: ignore[return-value]
    u, b_s = scaled.u, float(beta) / scaled.half
    e_s = eps[todo] / scaled.half
    lo, hi = u[:, None] - e_s[None, :], u[:, None] + e_s[None, :]
    if solver == "active-set" and op.adjacency is not None:
        previous = u
        for col, i in enumerate(todo):
            j, rounds = _active_set(u, lo[:, col], hi[:, col], op, previous)
            j, n, ok, res = _iterate(j[:, None], lo[:, [col]], hi[:, [col]], op, beta=b_s, max_iter=max_iter)
            previous = j[:, 0]
            out[i] = scaled.solution(j[:, 0], float(eps[i]), rounds + int(n[0]), bool(ok[0]), float(res[0]), beta)
        return out  # type: ignore[return-value]
    j, n, ok, res = _iterate(np.repeat(u[:, None], len(todo), axis=1), lo, hi, op, beta=b_s, max_iter=max_iter)
    for col, i in enumerate(todo):
        jc, nc, okc, rc = j[:, col], int(n[col]), bool(ok[col]), float(res[col])
        if finish and op.adjacency is not None:  # finish the plain iteration at the (unique) fixed point
            jc, rounds = _active_set(u, lo[:, col], hi[:, col], op, jc)
            jv, nv, okv, rv = _iterate(jc[:, None], lo[:, [col]], hi[:, [col]], op, beta=b_s, max_iter=max_iter)
            jc, nc, okc, rc = jv[:, 0], nc + rounds + int(nv[0]), bool(okv[0]), float(rv[0])
        elif finish:  # the paper's rule: the fixed point nearest to where the iteration stopped
            fixed = _finish_paper(jc, lo[:, col], hi[:, col], op, rc)
            if fixed is not None:
                jc, rc = fixed
                nc, okc = nc + 1, okc or rc <= b_s
        out[i] = scaled.solution(jc, float(eps[i]), nc, okc, rc, beta)
    return out  # type: ignore[return-value]


def _finish_paper(
    j: np.ndarray, lo: np.ndarray, hi: np.ndarray, op: ERMOperator, residual: float
) -> tuple[np.ndarray, float] | None:
    """The fixed point of the printed rule with the pinned points of ``j``, nearest to ``j``.

    With ``L = diag(row_sum) - weights`` a step is ``clip(j - L j)``. Points at
    a band edge that the step pushes outwards stay pinned; the others solve
    ``(L j)_free = 0``, by the least-squares solution closest to ``j`` (a
    closed group of mutual neighbours with nobody pinned has a line of
    solutions: the constant nearest its current values). Returns the new
    ``j`` and its step residual, or None when that is not smaller than
    ``residual`` or the correction is not small (the pins were not yet the
    final ones).
    """
    lap = csr_matrix(diags(op.row_sum) - op.weights)
    pull = -(lap @ j)
    width = float(np.max(hi - lo))
    edge = 1e-9 * width
    up = (j >= hi - edge) & (pull > 0)
    down = (j <= lo + edge) & (pull < 0)
    jp = np.where(up, hi, np.where(down, lo, j))
    free = np.flatnonzero(~(up | down))
    if free.size:
        lff = lap[free][:, free]
        rhs = -(lap[free] @ jp)  # the correction of the free values: L_ff delta = -(L j)_free
        if free.size <= _DIRECT_MAX_SIZE:
            delta = np.linalg.lstsq(lff.toarray(), rhs, rcond=None)[0]
        else:
            delta = lsqr(lff, rhs, atol=1e-14, btol=1e-14, iter_lim=20_000)[0]
        jp[free] = jp[free] + delta
    jp = np.clip(jp, lo, hi)
    if not np.isfinite(jp).all():
        return None
    new_res = float(np.abs(_step(jp[:, None], lo[:, None], hi[:, None], op)[:, 0] - jp).sum())
    moved = float(np.abs(jp - j).sum())
    if new_res < residual and moved <= 1e6 * max(residual, np.finfo(float).tiny):
        return jp, new_res
    return None


class _Scaled:
    """The values mapped to ``[-1, 1]`` (``u = (J - centre) / half``), computed without overflow."""

    def __init__(self, J: np.ndarray) -> None:
        top, bottom = float(J.max()), float(J.min())
        self.centre, self.half = top / 2 + bottom / 2, top / 2 - bottom / 2
        self.constant = not (self.half > 0 and np.isfinite(self.half))
        self.u = (J - self.centre) / self.half if not self.constant else np.zeros_like(J)

    def to_unit(self, v: np.ndarray) -> np.ndarray:
        return (v - self.centre) / self.half

    def solution(
        self, j: np.ndarray, eps: float, n_iter: int, converged: bool, residual: float, beta: float
    ) -> ERMSolution:
        if not converged:
            logger.warning(
                "ERM at eps=%.6g stopped at the iteration cap or a non-finite step (%d steps) with "
                "sum|dj|=%.3g > beta=%.3g; this level is flagged as not converged",
                eps,
                n_iter,
                residual * self.half,
                beta,
            )
        return ERMSolution(self.centre + self.half * j, eps, n_iter, converged, residual * self.half)


def _iterate(
    j: np.ndarray, lo: np.ndarray, hi: np.ndarray, op: ERMOperator, *, beta: float, max_iter: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The paper's iteration on the columns of ``j`` (one per eps), each until its own step moves it by <= beta.

    Returns ``(j, n_iter, converged, residual)``; a column stops unconverged at
    the cap or at a non-finite step (keeping its last finite iterate).
    """
    k = j.shape[1]
    n_iter = np.full(k, max_iter, dtype=int)
    converged = np.zeros(k, dtype=bool)
    residual = np.full(k, np.inf)
    active = np.arange(k)
    j = j.copy()
    weights = op.weights.toarray() if j.shape[0] <= _DENSE_MAX_SIZE else op.weights
    for it in range(1, max_iter + 1):
        cur = j[:, active]
        new = _step(cur, lo[:, active], hi[:, active], op, weights)
        r = np.abs(new - cur).sum(axis=0)
        finite = np.isfinite(r)
        j[:, active[finite]] = new[:, finite]
        residual[active] = r
        done = (r <= beta) | ~finite
        if done.any():
            stop = active[done]
            n_iter[stop] = it
            converged[stop] = finite[done]
            active = active[~done]
            if active.size == 0:
                break
    return j, n_iter, converged, residual


def _active_set(
    J: np.ndarray, lo: np.ndarray, hi: np.ndarray, op: ERMOperator, start: np.ndarray
) -> tuple[np.ndarray, int]:
    """Fixed point of ``j = clip(W j)`` (normalised rule) by a primal-dual active-set method.

    The fixed points are the KKT points of ``min 1/2 j^T (D - A) j`` over the
    band (``W = D^-1 A``, ``A`` symmetric): a convex QP whose minimiser is
    unique up to a constant shift, so this is the limit of the Mann iteration
    from any start. Each round pins the points whose ``W j`` lies beyond their
    band and solves the Laplace equation on the others; rounds stop when the
    sets repeat (Hintermueller, Ito & Kunisch, SIAM J. Optim. 13, 2003) or at
    the cap, the last iterate then being returned for the iteration to finish.
    """
    if float(lo.max()) <= float(hi.min()):  # eps >= range / 2: a constant fits every band
        return np.full(J.size, (float(lo.max()) + float(hi.min())) / 2), 0
    sparse_lap = _laplacian(op.adjacency)
    # small: dense blocks and LU (sparse indexing costs far more than the solve)
    lap: csr_matrix | np.ndarray = sparse_lap.toarray() if J.size <= _DENSE_MAX_SIZE else sparse_lap
    j = np.clip(np.where(np.isfinite(start), start, J), lo, hi)
    up: np.ndarray | None = None
    down: np.ndarray | None = None
    for rounds in range(1, _MAX_ROUNDS + 1):
        wj = op.weights @ j
        new_up, new_down = wj > hi, wj < lo
        if up is not None and down is not None and np.array_equal(new_up, up) and np.array_equal(new_down, down):
            return j, rounds
        up, down = new_up, new_down
        j = np.clip(_solve_free(lap, j, lo, hi, up, down, op.n_dims), lo, hi)
    logger.debug("ERM active set did not settle in %d rounds; iterating from there", _MAX_ROUNDS)
    return j, _MAX_ROUNDS


def _laplacian(adjacency: csr_matrix) -> csr_matrix:
    degree = np.asarray(adjacency.sum(axis=1)).ravel()
    return csr_matrix(diags(degree) - adjacency)


def _solve_free(
    lap: csr_matrix | np.ndarray,
    j: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    up: np.ndarray,
    down: np.ndarray,
    n_dims: int,
) -> np.ndarray:
    """Pin ``up``/``down`` at their edges and solve ``(L j)_free = 0`` for the rest."""
    j = np.where(up, hi, np.where(down, lo, j))
    free = ~(up | down)
    if not free.any():
        return j
    if free.all():  # nothing pinned: no unique harmonic solution; restart from the mid-range
        return np.clip(np.full(j.size, (float(lo.max()) + float(hi.min())) / 2), lo, hi)
    f = np.flatnonzero(free)
    rhs = -(lap[f] @ np.where(free, 0.0, j))
    if isinstance(lap, np.ndarray):
        j[f] = _solve_dense(lap[np.ix_(f, f)], rhs, j[f])
        return j
    lff = lap[f][:, f]
    j[f] = _solve_spd(lff, rhs, j[f], direct=n_dims <= _DIRECT_MAX_DIMS or f.size <= _DIRECT_MAX_SIZE)
    return j


def _solve_dense(a: np.ndarray, rhs: np.ndarray, guess: np.ndarray) -> np.ndarray:
    """A small Laplacian block by dense LU, retried with the diagonal shift of :func:`_lu_solve`, else least squares.

    Always finite (the guess when nothing else is).
    """
    shift = 1e-12 * float(np.abs(np.diag(a)).max(initial=1.0))
    with np.errstate(all="ignore"):
        for m in (a, a + shift * np.eye(a.shape[0])):
            try:
                sol = np.linalg.solve(m, rhs)
            except np.linalg.LinAlgError:  # exactly singular
                continue
            if np.isfinite(sol).all():
                return sol
        try:
            sol = np.linalg.lstsq(a, rhs, rcond=None)[0]
        except np.linalg.LinAlgError:  # the SVD did not converge
            return guess
    return sol if np.isfinite(sol).all() else guess


def _solve_spd(a: csr_matrix, rhs: np.ndarray, guess: np.ndarray, *, direct: bool) -> np.ndarray:
    """Solve a graph-Laplacian block: sparse LU or Jacobi-CG, each falling back on the other.

    LU for small or low-dimensional systems (little fill-in), else CG; a
    singular factor is retried with a diagonal shift of 1e-12 of the largest
    degree, a stalled CG with LU, and what still fails with a bounded LSQR
    (a least-squares, pseudo-inverse-like solution). The result is always
    finite (the guess when nothing else is).
    """
    tried_lu = False
    if direct:
        sol, tried_lu = _lu_solve(a, rhs), True
        if sol is not None:
            return sol
    with np.errstate(all="ignore"):
        sol, info = cg(
            a,
            rhs,
            x0=guess,
            rtol=_CG_RTOL,
            atol=0.0,
            maxiter=_CG_MAXITER,
            M=diags(1.0 / np.maximum(a.diagonal(), np.finfo(float).tiny)),
        )
    if info == 0 and np.isfinite(sol).all():
        return sol
    logger.debug("ERM active-set CG stopped with info=%d; trying a direct solve", info)
    if not tried_lu:
        lu = _lu_solve(a, rhs)
        if lu is not None:
            return lu
    with np.errstate(all="ignore"):
        sol = lsqr(a, rhs, x0=guess, atol=1e-12, btol=1e-12, iter_lim=min(10 * a.shape[0] + 100, 20_000))[0]
    return sol if np.isfinite(sol).all() else guess


def _lu_solve(a: csr_matrix, rhs: np.ndarray) -> np.ndarray | None:
    """Sparse LU solve, retried once with a small diagonal shift; None when both fail."""
    shift = 1e-12 * float(np.abs(a.diagonal()).max(initial=1.0))
    for m in (a, a + diags(np.full(a.shape[0], shift))):
        try:
            with np.errstate(all="ignore"):
                sol = splu(csc_matrix(m), permc_spec="COLAMD").solve(rhs)
        except RuntimeError:  # "Factor is exactly singular"
            continue
        if np.isfinite(sol).all():
            return sol
    return None


def _step(
    j: np.ndarray, lo: np.ndarray, hi: np.ndarray, op: ERMOperator, weights: csr_matrix | np.ndarray | None = None
) -> np.ndarray:
    """One step of the rule on the columns of ``j`` (``weights``: ``op.weights``, or the same as a dense array)."""
    w = op.weights if weights is None else weights
    if op.step == "normalized":
        target = np.clip(w @ j, lo, hi)
        return j + op.alpha * (target - j)
    return np.clip(j + w @ j - op.row_sum[:, None] * j, lo, hi)


@dataclass(frozen=True)
class ERMCurve:
    """The ERM persistence curve over a grid of eps.

    Attributes:
        eps: the grid, objective units.
        n_interior, n_one_sided: counts of interior (global + local) and
            one-sided maxima of the converged ``j`` per level.
        converged, n_iter: per level, see :class:`ERMSolution`.
        maxima: the :class:`MaximaResult` of each level.
    """

    eps: np.ndarray
    n_interior: np.ndarray
    n_one_sided: np.ndarray
    converged: np.ndarray
    n_iter: np.ndarray
    maxima: tuple[MaximaResult, ...]

    def death_eps(self, rows: np.ndarray, *, interior_only: bool = False) -> np.ndarray:
        """First grid eps at which each of ``rows`` is no longer a maximum (NaN: never).

        ``interior_only``: no longer an *interior* (global or local) maximum
        (a row that turns one-sided counts as gone).
        """
        out = np.full(len(rows), np.nan)
        for i, r in enumerate(rows):
            for e, level in zip(self.eps, self.maxima):
                if not _is_maximum(level, int(r), interior_only):
                    out[i] = e
                    break
        return out

    def first_eps(self, counts: np.ndarray, value: int) -> float | None:
        """Smallest grid eps at which ``counts == value`` (None: never)."""
        hit = np.flatnonzero(counts == value)
        return float(self.eps[hit[0]]) if hit.size else None


def _is_maximum(level: MaximaResult, row: int, interior_only: bool) -> bool:
    hit = np.flatnonzero(level.index == row)
    if hit.size == 0:
        return False
    return not interior_only or level.kind[int(hit[0])] != "one-sided"


def neighborhood_operator(nb: Neighborhoods, *, step: str = "normalized", alpha: float | None = None) -> ERMOperator:
    """:func:`erm_operator` on the ``N + 1`` nearest neighbours of ``nb`` (the paper's ERM neighbourhood)."""
    n_nb = nb.n_dims + 1
    return erm_operator(nb.X, nb.base_dist[:, :n_nb], nb.base_idx[:, :n_nb], step=step, alpha=alpha, tree=nb.tree)


def erm_persistence(
    J: np.ndarray,
    eps_grid: np.ndarray,
    neighborhoods: Neighborhoods,
    *,
    tie: float,
    beta: float,
    max_iter: int = DEFAULT_MAX_ITER,
    step: str = "normalized",
    alpha: float | None = None,
    cache: HullCache | None = None,
    solver: str = "active-set",
    operator: ERMOperator | None = None,
) -> ERMCurve:
    """Solve the ERM at every eps of ``eps_grid`` and count the maxima of ``j``.

    The levels are solved by :func:`erm_solve_many` (active-set levels in
    order, each started from the previous solution; plain iterations all
    together, then finished at their fixed points). The neighbour lists and
    the hull tests are shared across levels (``neighborhoods``, ``cache``).
    ``tie`` is the absolute tie tolerance of the maxima test (tao-opt:
    relative to the range of ``J``, not of ``j``). ``operator``: the
    :func:`erm_operator` of these neighbourhoods, when the caller already has
    it (``step`` and ``alpha`` are then its own); built here otherwise.
    """
    nb = neighborhoods
    op = neighborhood_operator(nb, step=step, alpha=alpha) if operator is None else operator
    cache = HullCache() if cache is None else cache
    levels, conv, iters = [], [], []
    for sol in erm_solve_many(J, np.asarray(eps_grid, dtype=float), op, beta=beta, max_iter=max_iter, solver=solver):
        levels.append(classify_maxima(nb.X, sol.j, tie=tie, neighborhoods=nb, cache=cache))
        conv.append(sol.converged)
        iters.append(sol.n_iter)
    return ERMCurve(
        np.asarray(eps_grid, dtype=float),
        np.array([lv.n_interior for lv in levels], dtype=int),
        np.array([lv.n_one_sided for lv in levels], dtype=int),
        np.array(conv, dtype=bool),
        np.array(iters, dtype=int),
        tuple(levels),
    )
