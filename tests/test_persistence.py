"""Tests of tao_opt.topology.persistence: exact 0-dim persistence on the kNN graph."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from tao_opt.topology.persistence import (
    default_graph_k,
    exact_count,
    graph_bound_count,
    knn_graph_edges,
    superlevel_persistence,
)


def path_edges(m: int) -> np.ndarray:
    return np.array([[i, i + 1] for i in range(m - 1)])


def n_components(edges: np.ndarray, m: int) -> int:
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(m, m))
    return connected_components(graph, directed=False)[0]


def bumps(X: np.ndarray, centres: np.ndarray, width: float = 0.08) -> np.ndarray:
    d2 = ((X[:, None, :] - centres[None, :, :]) ** 2).sum(-1)
    return np.exp(-d2 / (2 * width**2)).sum(1)


def test_path_graph_hand_computed():
    #        0  1  2  3  4  5  6
    values = np.array([0.0, 3.0, 1.0, 5.0, 2.0, 4.0, 0.0])
    d = superlevel_persistence(values, path_edges(7))
    # peak 3 (5.0) is global: prominence = range 5; peak 5 (4.0) dies at vertex 4
    # (2.0), peak 1 (3.0) at vertex 2 (1.0): both 2.0, the higher peak listed first
    assert d.peaks.tolist() == [3, 5, 1]
    assert d.prominence.tolist() == [5.0, 2.0, 2.0]
    assert d.death_value.tolist() == [0.0, 2.0, 1.0]
    assert d.merged_into.tolist() == [-1, 3, 3]


def test_elder_rule_merges_into_highest_peak():
    # star: centre 0 (value 0) joins peaks of value 1, 2, 3 at once
    values = np.array([0.0, 1.0, 2.0, 3.0])
    edges = np.array([[0, 1], [0, 2], [0, 3]])
    d = superlevel_persistence(values, edges)
    assert d.peaks.tolist() == [3, 2, 1]
    assert d.prominence.tolist() == [3.0, 2.0, 1.0]
    assert d.merged_into.tolist() == [-1, 3, 3]


def test_plateau_has_no_strict_peak():
    # plateau 1, 2, 3 of value 2: ties are not lower, so no graph maximum at all
    values = np.array([0.0, 2.0, 2.0, 2.0, 0.0])
    d = superlevel_persistence(values, path_edges(5))
    assert d.peaks.tolist() == []
    assert graph_bound_count(d.prominence, 0.0) == 0


def test_tied_plateau_still_kills_a_lower_peak():
    # the plateau 0-1 (value 3) is not counted, but the peak 3 (value 2) still merges
    # into it at vertex 2 (value 0): its prominence is 2, not the range 3
    values = np.array([3.0, 3.0, 0.0, 2.0, -0.5])
    d = superlevel_persistence(values, path_edges(5))
    assert d.peaks.tolist() == [3]
    assert d.prominence.tolist() == [2.0]


def test_tie_tolerance_as_in_the_maximality_test():
    values = np.array([0.0, 1.0, 1.0 - 1e-7, 0.0])
    assert superlevel_persistence(values, path_edges(4)).peaks.tolist() == [1]
    assert superlevel_persistence(values, path_edges(4), tie=1e-6).peaks.tolist() == []


def test_ties_example_graph_bound_is_zero_like_the_erm():
    # x = 0..9 with a plateau at the top: no maximum (ties are not lower)
    from tao_opt import analyze

    x = np.arange(10.0)
    y = np.array([0, 1, 2, 3, 3, 3, 2, 1, 0, -1.0])
    p = analyze(x, y, levels=20).persistence
    assert (p.erm_interior + p.erm_one_sided == 0).all()
    assert (p.exact == 0).all() and (p.exact_interior == 0).all()
    assert (p.erm_interior + p.erm_one_sided >= p.exact).all()


def test_two_equal_peaks_tie():
    values = np.array([1.0, 0.0, 1.0])
    d = superlevel_persistence(values, path_edges(3))
    assert d.peaks.tolist() == [0, 2]
    assert d.prominence.tolist() == [1.0, 1.0]
    assert d.merged_into.tolist() == [-1, 0]


def test_peaks_are_graph_maxima():
    rng = np.random.default_rng(1)
    X = rng.random((300, 3))
    y = np.sin(5 * X).sum(1)
    edges = knn_graph_edges(X, default_graph_k(3))
    d = superlevel_persistence(y, edges)
    higher = np.zeros(300, dtype=bool)
    a, b = edges[:, 0], edges[:, 1]
    np.logical_or.at(higher, a, y[b] > y[a])
    np.logical_or.at(higher, b, y[a] > y[b])
    assert sorted(d.peaks.tolist()) == np.flatnonzero(~higher).tolist()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_prominences_agree_with_gudhi_tomato(seed):
    tomato = pytest.importorskip("gudhi.clustering.tomato")
    rng = np.random.default_rng(seed)
    X = rng.random((400, 2))
    y = np.sin(7 * X[:, 0]) * np.cos(5 * X[:, 1]) + 0.05 * rng.standard_normal(400)
    edges = knn_graph_edges(X, 5)
    ours = superlevel_persistence(y, edges)
    neighbours: list[list[int]] = [[] for _ in range(400)]
    for i, j in edges:
        neighbours[i].append(int(j))
        neighbours[j].append(int(i))
    t = tomato.Tomato(graph_type="manual", density_type="manual", merge_threshold=0)
    t.fit(neighbours, weights=y)
    gudhi_pairs = t.diagram_
    assert len(gudhi_pairs) == len(ours) - 1  # GUDHI lists only finite points
    assert len(ours) > 5
    finite = ours.merged_into >= 0
    ours_pairs = np.stack([y[ours.peaks[finite]], ours.death_value[finite]], axis=1)
    np.testing.assert_allclose(
        ours_pairs[np.lexsort(ours_pairs.T[::-1])],
        gudhi_pairs[np.lexsort(gudhi_pairs.T[::-1])],
    )
    np.testing.assert_allclose(t.max_weight_per_cc_, [y.max()])


def test_knn_graph_symmetrised_and_unique():
    rng = np.random.default_rng(3)
    X = rng.random((200, 2))
    edges = knn_graph_edges(X, 3)
    assert (edges[:, 0] < edges[:, 1]).all()
    assert len(np.unique(edges, axis=0)) == len(edges)
    # every point is joined to its 3 nearest neighbours
    d2 = ((X[:, None] - X[None]) ** 2).sum(-1)
    np.fill_diagonal(d2, np.inf)
    nearest = np.argsort(d2, axis=1)[:, :3]
    have = set(map(tuple, edges.tolist()))
    for i in range(200):
        for j in nearest[i]:
            assert (min(i, j), max(i, j)) in have


def test_knn_graph_joins_clusters_by_shortest_edges():
    rng = np.random.default_rng(4)
    # three well separated clusters: the plain 3-NN graph has 3 components
    centres = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 25.0]])
    X = np.concatenate([c + rng.random((30, 2)) for c in centres])
    edges = knn_graph_edges(X, 3)
    assert n_components(edges, 90) == 1
    # the joining edges are the closest pairs between clusters 0-1 and 1-2
    label = np.repeat([0, 1, 2], 30)
    cross = edges[label[edges[:, 0]] != label[edges[:, 1]]]
    assert len(cross) == 2
    for a, b in [(0, 1), (1, 2)]:
        A, B = X[label == a], X[label == b]
        best = np.sqrt(((A[:, None] - B[None]) ** 2).sum(-1)).min()
        lengths = [np.linalg.norm(X[i] - X[j]) for i, j in cross if {label[i], label[j]} == {a, b}]
        assert lengths == [pytest.approx(best)]


def test_knn_graph_many_small_components_connected():
    rng = np.random.default_rng(5)
    X = np.concatenate([rng.random((3, 3)) * 0.01 + 5 * rng.random(3) for _ in range(40)])
    edges = knn_graph_edges(X, 1)
    assert n_components(edges, len(X)) == 1


def test_exact_count_monotone_and_zero_at_half_range():
    rng = np.random.default_rng(6)
    X = rng.random((500, 2))
    y = np.sin(9 * X[:, 0]) + np.sin(8 * X[:, 1]) + 0.1 * rng.standard_normal(500)
    # the default graph sees exactly the 4 peaks of sin(9x) + sin(8y) on the unit square
    assert len(superlevel_persistence(y, knn_graph_edges(X, default_graph_k(2)))) == 4
    d = superlevel_persistence(y, knn_graph_edges(X, 6))  # a sparse graph: many noise peaks
    half = (y.max() - y.min()) / 2
    eps = np.linspace(0, half, 60)
    counts = exact_count(d.prominence, eps)
    assert counts.shape == (60,)
    assert counts[0] == len(d) > 10
    assert (np.diff(counts) <= 0).all()
    assert counts[-1] == 0
    assert exact_count(d.prominence, half) == 0
    assert exact_count(d.prominence, half * 0.999) == 1
    assert isinstance(exact_count(d.prominence, 0.0), int)


def test_exact_count_by_hand():
    p = np.array([5.0, 2.0, 2.0, 0.5])
    assert exact_count(p, np.array([0.0, 0.25, 0.9, 1.0, 2.4, 2.5])).tolist() == [4, 3, 3, 1, 1, 0]


def test_known_landscape_count():
    rng = np.random.default_rng(7)
    centres = np.array([[0.2, 0.2], [0.8, 0.25], [0.5, 0.8]])
    X = rng.random((1500, 2))
    noise = 0.02
    y = bumps(X, centres) + rng.uniform(-noise, noise, 1500)
    d = superlevel_persistence(y, knn_graph_edges(X, default_graph_k(2)))
    assert len(d) > 3  # noise makes spurious graph maxima
    assert exact_count(d.prominence, noise) == 3
    # the three survivors are near the bump centres
    top = X[d.peaks[:3]]
    dist = np.sqrt(((top[:, None] - centres[None]) ** 2).sum(-1)).min(0)
    assert (dist < 0.08).all()


def test_default_graph_k_at_least_n_plus_one():
    for n in range(1, 30):
        assert default_graph_k(n) >= n + 1
    # the rule chosen by benchmarks/choose_graph_k.py: max(2N + 2, 24)
    assert [default_graph_k(n) for n in (1, 2, 4, 10, 11, 12, 20)] == [24, 24, 24, 24, 24, 26, 42]
    with pytest.raises(ValueError):
        default_graph_k(0)
