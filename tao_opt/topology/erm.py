"""The elastic response model (ERM) and its persistence curve.

The paper's iteration (issue 3, "Anti-noise"): start from ``j_0 = J``; each
step moves ``j^m`` by ``alpha / (N + 1)`` times ``sum_k (j^k - j^m) / ||b^k - b^m||``
over its ``N + 1`` nearest neighbours, then clips it to ``[J^m - eps, J^m + eps]``;
stop when ``sum_m |j_n^m - j_{n-1}^m| <= beta``. Counting the maxima of the
converged ``j`` over a grid of ``eps`` gives the persistence curve: maxima
that survive a large ``eps`` are features, the others noise.

Step rules (``step=``):

``"normalized"`` (default)
    Neighbours: the ``N + 1`` nearest, *symmetrised* (a point also feels the
    points that count it among their ``N + 1`` nearest) and joined into one
    component by the shortest edges (:func:`~tao_opt.topology.persistence.knn_graph_edges`
    with ``k = N + 1``). Weights: the paper's inverse distances normalised per
    point, ``w_mk = (1/d_mk) / sum_k' (1/d_mk')``, so ``W j`` is a weighted mean
    of the neighbours. Step: the Krasnosel'skii-Mann relaxation
    ``j <- (1 - alpha) j + alpha clip(W j)`` with ``0 < alpha <= 1`` (default 0.5).

    Why it converges for every data set: ``T(j) = clip(W j)`` maps the box
    ``[J - eps, J + eps]`` into itself and is non-expansive in the max norm
    (``W`` is row-stochastic, the clip a coordinate-wise projection); for
    ``alpha < 1`` the Mann iterates of a non-expansive map of a compact convex
    set converge to a fixed point (Ishikawa 1976, Proc. AMS 59, 65-71). The
    fixed points are those of the paper's rule for any positive step:
    ``j^m`` is the weighted mean of its neighbours or sits on its band edge
    with the mean beyond it. The clip is applied before the relaxation (that
    is what the proof needs; the iterate stays in the band as a convex
    combination of two points of it); ``alpha = 1`` is the paper's step with
    normalised weights (no proof: guarded by the iteration cap).

    Why symmetrised: with the directed ``N + 1`` nearest neighbours, a group
    of mutual nearest neighbours feels nobody outside it and settles on its
    own flat plateau; such floating plateaus are not maxima (ties), so the
    count could drop below the proven lower bound ``#{p > 2 eps}``, and at
    ``eps >= (max J - min J) / 2`` many would remain. On a connected symmetric
    graph the maximum principle leaves flat regions only where a point is
    pinned at its band edge, and at ``eps >= (max J - min J) / 2`` the fixed
    point is unique and constant (the mid-range value): no maximum is left.
    Solver: the fixed point is the minimiser of the graph Dirichlet energy
    over the band (see :func:`_active_set`), so by default (``solver=
    "active-set"``) it is computed directly by a primal-dual active-set
    method and then checked with the paper's stopping test (one step of the
    iteration moves ``j`` by at most beta); ``solver="iterate"`` runs the
    plain iteration from ``j_0 = J``. Both reach the same fixed point; the
    iteration needs thousands of steps where the solver needs 5 to 15 rounds.
``"paper"``
    Exactly as printed: the directed ``N + 1`` nearest neighbours and the raw
    weights; the step of point ``m`` is ``alpha / (N + 1) * sum_k 1/d_mk`` times
    a mean difference, which exceeds 1 (overshoot, divergence) when two points
    are close. The default alpha, ``(N + 1) / (2 max_m sum_k 1/d_mk)``, keeps
    every such factor at most 1/2. Use it to reproduce published numbers; a
    run that hits the iteration cap is flagged, never silently used.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix, diags
from scipy.sparse.linalg import cg, splu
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
#: solver, then the paper's stopping test; ``"iterate"``: plain iteration from ``j_0 = J``.
SOLVERS = ("active-set", "iterate")
_MAX_ROUNDS = 60
_CG_RTOL = 1e-10
_CG_MAXITER = 5000
_DIRECT_MAX_DIMS = 2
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


def erm_operator(X: np.ndarray, dist: np.ndarray, idx: np.ndarray, *, step: str = "normalized",
                 alpha: float | None = None, tree: cKDTree | None = None) -> ERMOperator:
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
        d = np.linalg.norm(X[edges[:, 0]] - X[edges[:, 1]], axis=1)
        rows = np.concatenate([edges[:, 0], edges[:, 1]])
        cols = np.concatenate([edges[:, 1], edges[:, 0]])
        inv = np.concatenate([1.0 / d, 1.0 / d])
        adjacency = csr_matrix((inv, (rows, cols)), shape=(m, m))
        w = csr_matrix(adjacency.multiply(1.0 / np.asarray(adjacency.sum(axis=1)).ravel()[:, None]))
        return ERMOperator(w, np.ones(m), step, DEFAULT_ALPHA if alpha is None else float(alpha), adjacency,
                           X.shape[1])
    inv = 1.0 / dist
    if alpha is None:
        alpha = n_nb / (2.0 * float(inv.sum(axis=1).max()))
    coef = alpha / n_nb * inv
    w = csr_matrix((coef.ravel(), (np.repeat(np.arange(m), n_nb), idx.ravel())), shape=(m, m))
    return ERMOperator(w, coef.sum(axis=1), step, float(alpha))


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
) -> ERMSolution:
    """Solve the ERM in the band ``[J - eps, J + eps]``.

    Args:
        J: the data values, shape ``(M,)``.
        eps: band half-width, objective units, >= 0.
        op: the operator from :func:`erm_operator`.
        beta: stop when one step changes ``j`` by ``sum |j_n - j_{n-1}| <= beta``.
        max_iter: cap on the iteration steps; hitting it sets ``converged=False``.
        solver: ``"active-set"`` (default; ``"normalized"`` operators only,
            others iterate) or ``"iterate"`` (the paper's plain iteration from
            ``j_0 = J``). See :data:`SOLVERS`.
        start: initial guess for the active-set solver (e.g. the solution at
            a neighbouring eps); it changes the work, not the fixed point.

    Returns:
        An :class:`ERMSolution`. ``converged`` always means the paper's test
        ``sum |j_n - j_{n-1}| <= beta`` held at the returned ``j``.
    """
    if eps == 0:
        return ERMSolution(J.copy(), 0.0, 0, True, 0.0)
    lo, hi = J - eps, J + eps
    j, done = J.copy(), 0
    if solver == "active-set" and op.adjacency is not None:
        j, done = _active_set(J, lo, hi, op, J if start is None else start)
    return _iterate(j, float(eps), lo, hi, op, beta=beta, max_iter=max_iter, done=done)


def _iterate(j: np.ndarray, eps: float, lo: np.ndarray, hi: np.ndarray, op: ERMOperator, *, beta: float,
             max_iter: int, done: int) -> ERMSolution:
    """The paper's iteration from ``j`` until one step moves ``j`` by at most beta (or the cap)."""
    residual = np.inf
    for it in range(done + 1, max_iter + 1):
        j_new = _step(j, lo, hi, op)
        residual = float(np.abs(j_new - j).sum())
        j = j_new
        if residual <= beta:
            return ERMSolution(j, eps, it, True, residual)
    logger.warning(
        "ERM at eps=%.6g hit the iteration cap (%d) with sum|dj|=%.3g > beta=%.3g; "
        "this level is flagged as not converged", eps, max_iter, residual, beta,
    )
    return ERMSolution(j, eps, max_iter, False, residual)


def _active_set(J: np.ndarray, lo: np.ndarray, hi: np.ndarray, op: ERMOperator,
                start: np.ndarray) -> tuple[np.ndarray, int]:
    """Fixed point of ``j = clip(W j)`` by a primal-dual active-set method.

    With ``W = D^-1 A`` (``A`` symmetric) the fixed points of ``clip(W j)``
    are exactly the KKT points of ``min 1/2 j^T (D - A) j`` over the band:
    a free point has ``j = (W j)``, a point on its upper (lower) edge has
    ``W j`` above (below) it. The problem is a convex QP whose minimiser is
    unique up to a constant shift (and a shift is possible only for a
    constant ``j``), so this is the limit of the Mann iteration from any
    start, in particular from the paper's ``j_0 = J``. Each round fixes the
    points with ``W j`` beyond their band at that edge and solves the
    Laplace equation on the others (sparse LU for N <= 2, else CG with a
    Jacobi preconditioner); rounds stop
    when the sets repeat (Hintermueller, Ito & Kunisch, SIAM J. Optim. 13,
    2003). Returns the solution and the rounds made; when the rounds do not
    settle within the cap the last iterate is returned for the plain
    iteration to finish.
    """
    if float(lo.max()) <= float(hi.min()):  # eps >= range / 2: a constant fits every band
        return np.full(J.size, (float(lo.max()) + float(hi.min())) / 2), 0
    lap = _laplacian(op.adjacency)
    j = np.clip(start, lo, hi)
    up = down = None
    for rounds in range(1, _MAX_ROUNDS + 1):
        wj = op.weights @ j
        new_up, new_down = wj > hi, wj < lo
        if up is not None and np.array_equal(new_up, up) and np.array_equal(new_down, down):
            return j, rounds
        up, down = new_up, new_down
        j = _solve_free(lap, j, lo, hi, up, down, op.n_dims)
    logger.debug("ERM active set did not settle in %d rounds; iterating from there", _MAX_ROUNDS)
    return np.clip(j, lo, hi), _MAX_ROUNDS


def _laplacian(adjacency: csr_matrix) -> csr_matrix:
    degree = np.asarray(adjacency.sum(axis=1)).ravel()
    return csr_matrix(diags(degree) - adjacency)


def _solve_free(lap: csr_matrix, j: np.ndarray, lo: np.ndarray, hi: np.ndarray, up: np.ndarray,
                down: np.ndarray, n_dims: int) -> np.ndarray:
    """Pin ``up``/``down`` at their edges and solve ``(L j)_free = 0`` for the rest."""
    j = np.where(up, hi, np.where(down, lo, j))
    free = ~(up | down)
    if not free.any():
        return j
    if free.all():  # nothing pinned: no unique harmonic solution; restart from the mid-range
        return np.clip(np.full(j.size, (float(lo.max()) + float(hi.min())) / 2), lo, hi)
    f = np.flatnonzero(free)
    lff = lap[f][:, f]
    rhs = -(lap[f] @ np.where(free, 0.0, j))
    j[f] = _solve_spd(lff, rhs, j[f], direct=n_dims <= _DIRECT_MAX_DIMS)
    return j


def _solve_spd(a: csr_matrix, rhs: np.ndarray, guess: np.ndarray, *, direct: bool) -> np.ndarray:
    """Sparse LU for low-dimensional graphs (little fill-in, CG needs many steps), else Jacobi-CG."""
    if direct:
        return splu(a.tocsc(), permc_spec="COLAMD").solve(rhs)
    sol, info = cg(a, rhs, x0=guess, rtol=_CG_RTOL, atol=0.0, maxiter=_CG_MAXITER, M=diags(1.0 / a.diagonal()))
    if info != 0:
        logger.debug("ERM active-set CG stopped with info=%d", info)
    return sol


def _step(j: np.ndarray, lo: np.ndarray, hi: np.ndarray, op: ERMOperator) -> np.ndarray:
    if op.step == "normalized":
        target = np.clip(op.weights @ j, lo, hi)
        return j + op.alpha * (target - j)
    return np.clip(j + op.weights @ j - op.row_sum * j, lo, hi)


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

    With ``solver="iterate"`` each level iterates from ``j_0 = J`` (the
    paper's rule). The active-set solver finds the same fixed point (it does
    not depend on the start, see :func:`_active_set`) and is started from the
    previous level's solution, which saves rounds. The neighbour lists and the
    hull tests are shared across levels (``neighborhoods``, ``cache``).
    ``tie`` is the absolute tie tolerance of the maxima test (tao-opt:
    relative to the range of ``J``, not of ``j``). ``operator``: the
    :func:`erm_operator` of these neighbourhoods, when the caller already has
    it (``step`` and ``alpha`` are then its own); built here otherwise.
    """
    nb = neighborhoods
    op = neighborhood_operator(nb, step=step, alpha=alpha) if operator is None else operator
    cache = HullCache() if cache is None else cache
    levels, conv, iters = [], [], []
    previous = J
    for eps in np.asarray(eps_grid, dtype=float):
        sol = erm_solve(J, float(eps), op, beta=beta, max_iter=max_iter, solver=solver, start=previous)
        previous = sol.j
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
