"""0-dimensional persistence of the objective on a k-nearest-neighbour graph: the graph bound.

On the symmetrised kNN graph (``k >= N + 1``, joined into one component) a
*strict graph maximum* (every neighbour lower by more than the tie tolerance,
as in Property 1) is a paper maximum: its ``N + 1`` nearest neighbours are
lower. The superlevel-set persistence (union-find, elder rule, as GUDHI's
ToMATo) gives each graph maximum a prominence ``p``; by the stability
theorem (Cohen-Steiner, Edelsbrunner & Harer 2007) an eps-perturbation
without ties leaves at least ``#{p > 2 eps}`` graph maxima. So
:func:`graph_bound_count` is a lower bound on the paper's count *for that
graph*, not the fewest maxima any perturbation can leave (another ``k``
gives another, often larger, bound). Ties: a graph maximum with a neighbour
that is not lower (within ``tie``) is not counted, so a plateau has none.
Proofs and the choice of ``k``: ``docs/method.md``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, minimum_spanning_tree
from scipy.spatial import cKDTree

__all__ = [
    "PersistenceDiagram",
    "default_graph_k",
    "knn_graph_edges",
    "superlevel_persistence",
    "exact_count",
    "graph_bound_count",
]

logger = logging.getLogger("tao_opt.topology")

# Components up to this many points find their nearest outside point by one
# query of the global tree (the (s+1)-th nearest neighbour of a point of an
# s-point component is outside it); bigger ones build a tree of the rest.
_SMALL_COMPONENT = 64


@dataclass(frozen=True)
class PersistenceDiagram:
    """0-dimensional superlevel-set persistence of values on a graph.

    Attributes:
        peaks: indices (into the values) of the graph maxima, by decreasing
            prominence (ties: the higher peak first, in the index order of ties).
        prominence: peak value - death value, same units as the values; the
            global peak (and the top of any other component that never merges)
            gets ``max(values) - min(values)``.
        death_value: value at which each peak's component merges into one with
            a higher peak; ``min(values)`` for peaks that never die.
        merged_into: the peak each one merges into (the highest peak of the
            components meeting at its death vertex); -1 for peaks that never die.
    """

    peaks: np.ndarray
    prominence: np.ndarray
    death_value: np.ndarray
    merged_into: np.ndarray

    def __len__(self) -> int:
        return int(self.peaks.size)


def default_graph_k(n_dims: int) -> int:
    """Default number of nearest neighbours of the persistence graph in ``n_dims`` dimensions.

    Rule: ``k = max(2 N + 2, 24)`` (always >= N + 1, as the bound requires),
    chosen with ``benchmarks/choose_graph_k.py`` on landscapes of known peak
    count: sparser graphs split peaks through false valleys, denser ones merge
    peaks through shortcuts in high dimension (measurements: ``docs/design/0005-graph-k.md``).

    Raises:
        ValueError: if ``n_dims < 1``.
    """
    if n_dims < 1:
        raise ValueError(f"n_dims must be >= 1, got {n_dims!r}")
    return max(2 * n_dims + 2, 24)


def _unique_pairs(pairs: np.ndarray, m: int) -> np.ndarray:
    """Sorted unique rows of an (E, 2) array of vertex indices below ``m``."""
    code = np.unique(pairs[:, 0].astype(np.int64) * m + pairs[:, 1])
    return np.stack([code // m, code % m], axis=1).astype(np.intp)


def _knn_edges(Xn: np.ndarray, tree: cKDTree, k: int, neighbors: np.ndarray | None = None) -> np.ndarray:
    """Unique (i < j) edges of the symmetrised k-nearest-neighbour graph."""
    m = Xn.shape[0]
    k = min(k, m - 1)
    if k < 1:
        return np.zeros((0, 2), dtype=np.intp)
    if neighbors is not None:
        nbr = np.asarray(neighbors)[:, :k]
    else:
        _, nbr = tree.query(Xn, k=k + 1, workers=-1)
    rows = np.repeat(np.arange(m), nbr.shape[1])
    cols = nbr.reshape(-1)
    # the point itself is normally in column 0; dropping self-pairs by value
    # copes with distance ties (a point then keeps k + 1 neighbours)
    pairs = np.stack([np.minimum(rows, cols), np.maximum(rows, cols)], axis=1)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    return _unique_pairs(pairs, m)


def _nearest_outside(Xn: np.ndarray, tree: cKDTree, members: np.ndarray, inside: np.ndarray) -> tuple[float, int, int]:
    """Shortest edge (distance, a, b) from a point a of ``members`` to a point b outside."""
    s = members.size
    if s <= _SMALL_COMPONENT:
        dist, idx = tree.query(Xn[members], k=min(s + 1, Xn.shape[0]))
        dist, idx = dist.reshape(s, -1), idx.reshape(s, -1)
        dist = np.where(inside[idx], np.inf, dist)
        flat = int(np.argmin(dist))
        r, c = divmod(flat, dist.shape[1])
        return float(dist[r, c]), int(members[r]), int(idx[r, c])
    others = np.flatnonzero(~inside)
    dist, idx = cKDTree(Xn[others]).query(Xn[members], k=1)
    r = int(np.argmin(dist))
    return float(dist[r]), int(members[r]), int(others[idx[r]])


def _join_components(Xn: np.ndarray, tree: cKDTree, edges: np.ndarray) -> np.ndarray:
    """Add the shortest edges between components until the graph is connected (Boruvka)."""
    m = Xn.shape[0]
    extra: list[tuple[int, int]] = []
    while True:
        graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(m, m))
        n_comp, labels = connected_components(graph, directed=False)
        if n_comp == 1:
            break
        logger.debug("kNN graph has %d components; joining by shortest edges", n_comp)
        # Boruvka round: each component's shortest outgoing edge belongs to a
        # minimum spanning forest of the component graph; Kruskal on these
        # candidates (sorted, ties by endpoints) avoids cycles.
        candidates = []
        for c in range(n_comp):
            inside = labels == c
            candidates.append(_nearest_outside(Xn, tree, np.flatnonzero(inside), inside))
        parent = list(range(n_comp))

        def find(a: int, parent: list[int] = parent) -> int:
            while parent[a] != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            return a

        new = []
        for _, a, b in sorted(set((d, min(a, b), max(a, b)) for d, a, b in candidates)):
            ra, rb = find(labels[a]), find(labels[b])
            if ra != rb:
                parent[ra] = rb
                new.append((a, b))
        extra.extend(new)
        edges = np.concatenate([edges, np.asarray(new, dtype=edges.dtype).reshape(-1, 2)])
    if extra:
        edges = _unique_pairs(edges, m)
    return edges


def knn_graph_edges(
    Xn: np.ndarray, k: int, *, tree: cKDTree | None = None, neighbors: np.ndarray | None = None
) -> np.ndarray:
    """Edges of the connected, symmetrised k-nearest-neighbour graph of the points.

    Args:
        Xn: (M, N) points, normalised coordinates (Euclidean distances).
        k: neighbours per point (capped at M - 1). For the maxima bound of this
            module use ``k >= N + 1`` (see :func:`default_graph_k`).
        tree: a ``cKDTree`` of ``Xn`` to reuse (built when omitted).
        neighbors: the nearest neighbours of every point, other than itself,
            nearest first, shape ``(M, >= min(k, M - 1))`` (for example
            ``Neighborhoods.base_idx``), to skip the k-d tree query.

    Returns:
        (E, 2) integer array of unique edges ``i < j``, sorted; ``i -- j`` is an
        edge when either point is among the other's k nearest, plus, when that
        graph has several components, the shortest edges joining them (a
        minimum spanning forest of the components, built by Boruvka rounds of
        nearest-outside-point queries on k-d trees), so that the graph is
        connected.

    Raises:
        ValueError: if ``k < 1``.
    """
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k!r}")
    Xn = np.asarray(Xn, dtype=float)
    if Xn.shape[0] < 2:
        return np.zeros((0, 2), dtype=np.intp)
    if neighbors is not None and np.shape(neighbors)[1] < min(k, Xn.shape[0] - 1):
        raise ValueError(f"neighbors must have at least k = {k} columns, got shape {np.shape(neighbors)}")
    tree = cKDTree(Xn) if tree is None else tree
    return _join_components(Xn, tree, _knn_edges(Xn, tree, k, neighbors))


def _descending_rank(values: np.ndarray) -> np.ndarray:
    """Rank 0 = highest; equal values ordered by index (smaller index higher)."""
    order = np.lexsort((np.arange(values.size), -values))
    rank = np.empty(values.size, dtype=np.intp)
    rank[order] = np.arange(values.size)
    return rank


def _spanning_tree_edges(rank: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Edges of a minimum spanning forest for the weight max(rank[i], rank[j]).

    A vertex enters the filtration at its rank and an edge with its later
    endpoint, so the components of every superlevel set, and hence the
    persistence pairs, are those of this forest (Kruskal's invariant).
    """
    m = rank.size
    w = np.maximum(rank[edges[:, 0]], rank[edges[:, 1]]) + 1.0  # csgraph drops zero weights
    mst = minimum_spanning_tree(coo_matrix((w, (edges[:, 0], edges[:, 1])), shape=(m, m)).tocsr()).tocoo()
    return np.stack([mst.row, mst.col], axis=1)


def superlevel_persistence(values: np.ndarray, edges: np.ndarray, *, tie: float = 0.0) -> PersistenceDiagram:
    """0-dimensional persistence of the superlevel-set filtration of ``values`` on a graph.

    Union-find over the vertices in decreasing value (GUDHI's ToMATo with no
    merging threshold; equal values in index order): a vertex with no higher
    neighbour is born at its value; when components meet at vertex v, all but
    the one with the highest peak die at ``values[v]`` (elder rule). The work
    is done on a minimum spanning forest of the graph (same pairs, M - 1
    edges). Only *strict* peaks are kept in the diagram: a peak with a graph
    neighbour ``u`` with ``values[u] >= values[peak] - tie`` (not lower, as in
    the maximality test) is dropped, so a plateau contributes no peak while
    the pairs of the others are unchanged.

    Args:
        values: (M,) objective values (maximisation sense).
        edges: (E, 2) integer vertex pairs (any order, duplicates allowed), for
            example from :func:`knn_graph_edges`.
        tie: absolute tie tolerance, units of ``values``, >= 0 (tao-opt passes
            ``tie_tol * (max - min)``, the same as :func:`~tao_opt.topology.maxima.classify_maxima`).

    Returns:
        PersistenceDiagram; its prominences are in the units of ``values``.
        The highest peak never dies and gets prominence ``max - min``; so does
        the top of every other connected component (pass a connected graph).
        When the top is a plateau, no peak is immortal.
    """
    values = np.asarray(values, dtype=float)
    m = values.size
    rank = _descending_rank(values)
    order = np.argsort(rank)
    edges = np.asarray(edges, dtype=np.intp).reshape(-1, 2)
    tree_edges = _spanning_tree_edges(rank, edges) if len(edges) else edges
    # each forest edge is processed at its later (lower) endpoint
    lo = np.where(rank[tree_edges[:, 0]] > rank[tree_edges[:, 1]], tree_edges[:, 0], tree_edges[:, 1])
    hi = np.where(lo == tree_edges[:, 0], tree_edges[:, 1], tree_edges[:, 0])
    by_lo = np.argsort(rank[lo], kind="stable")
    lo, hi = lo[by_lo], hi[by_lo]
    starts = np.searchsorted(rank[lo], np.arange(m + 1))

    parent = np.arange(m)  # union-find; a root is its component's peak
    death = np.full(m, np.nan)
    into = np.full(m, -1)
    is_peak = np.zeros(m, dtype=bool)

    def find(a: int) -> int:
        root = a
        while parent[root] != root:
            root = parent[root]
        while parent[a] != root:
            parent[a], a = root, parent[a]
        return root

    for r, v in enumerate(order):
        s, e = starts[r], starts[r + 1]
        if s == e:
            is_peak[v] = True
            continue
        roots = {find(int(u)) for u in hi[s:e]}
        elder = min(roots, key=lambda p: rank[p])
        for p in roots:
            if p != elder:
                death[p] = values[v]
                into[p] = elder
                parent[p] = elder
        parent[v] = elder

    if len(edges):
        # a peak with a neighbour that is not lower is no strict graph maximum
        a, b = edges[:, 0], edges[:, 1]
        tied = np.zeros(m, dtype=bool)
        np.logical_or.at(tied, a, values[b] >= values[a] - tie)
        np.logical_or.at(tied, b, values[a] >= values[b] - tie)
        is_peak &= ~tied
    peaks = np.flatnonzero(is_peak)
    vmin = float(values.min()) if m else 0.0
    immortal = np.isnan(death[peaks])
    death_value = np.where(immortal, vmin, death[peaks])
    prominence = np.where(immortal, (float(values.max()) - vmin) if m else 0.0, values[peaks] - death_value)
    sort = np.lexsort((rank[peaks], -prominence))
    return PersistenceDiagram(
        peaks=peaks[sort],
        prominence=prominence[sort],
        death_value=death_value[sort],
        merged_into=into[peaks][sort],
    )


def graph_bound_count(prominence: np.ndarray, eps: float | np.ndarray) -> int | np.ndarray:
    """The graph bound ``#{p > 2 eps}``: strict graph maxima with prominence above ``2 eps``.

    A lower bound on the paper's count of maxima of the data (eps = 0) and of
    any eps-perturbation without ties, for the graph the prominences come from.

    Args:
        prominence: prominences from :func:`superlevel_persistence`.
        eps: perturbation amplitude (units of the values), scalar or array.

    Returns:
        An int for scalar ``eps``, else an int array of the shape of ``eps``.
        Non-increasing in eps; 0 from eps = (max - min) / 2 on.
    """
    p = np.sort(np.asarray(prominence, dtype=float))
    e = np.asarray(eps, dtype=float)
    counts = p.size - np.searchsorted(p, 2.0 * e, side="right")
    if e.ndim == 0:
        return int(counts)
    return counts.astype(int)


#: Former name of :func:`graph_bound_count` (kept for compatibility: the count is a bound, not exact).
exact_count = graph_bound_count
