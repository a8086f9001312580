import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from tao_opt.topology.duplicates import close_pairs, merge_duplicates


def test_repeats_merge_into_their_mean_with_count_and_spread():
    X = np.array([[0.1, 0.2], [0.5, 0.5], [0.1, 0.2], [0.1 + 1e-12, 0.2], [0.9, 0.1]])
    y = np.array([1.0, 5.0, 2.0, 3.0, 7.0])
    merged = merge_duplicates(X, y, tol=1e-9)
    np.testing.assert_allclose(merged.y, [2.0, 5.0, 7.0])
    np.testing.assert_array_equal(merged.counts, [3, 1, 1])
    np.testing.assert_allclose(merged.spread, [1.0, 0.0, 0.0])  # sample std of 1, 2, 3
    np.testing.assert_array_equal(merged.groups, [0, 1, 0, 0, 2])
    assert merged.has_repeats


@pytest.mark.parametrize("value", [0.1, 1e200, -7.3, 1e-300])
@pytest.mark.parametrize("k", [3, 5, 7, 13])
def test_exact_repeats_merge_into_their_value_with_no_spread(value, k):
    """k equal evaluations: the merged value is that value, not a rounded sum over k an ulp away
    (three copies of 0.1 sum to 0.30000000000000004), and the spread is exactly 0, so a noise-free
    objective's repeats agree exactly (found by the fuzzing run: 13 copies of 1e200 merged to
    9.999999999999998e199, below the data's range)."""
    merged = merge_duplicates(np.full((k, 2), 0.3), np.full(k, value), tol=1e-9)
    assert merged.y.tolist() == [value] and merged.spread.tolist() == [0.0]


def test_points_beyond_the_tolerance_stay_apart():
    X = np.array([[0.0], [2e-9], [1.0]])
    merged = merge_duplicates(X, np.array([1.0, 2.0, 3.0]), tol=1e-9)
    assert merged.y.size == 3 and not merged.has_repeats


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 6), st.sampled_from([1e-9, 1e-2, 0.1, 0.4]))
def testclose_pairs_equal_brute_force(seed, dim, tol):
    rng = np.random.default_rng(seed)
    X = rng.random((60, dim))
    X[10:20] = X[:10] + rng.normal(0, tol / 10, (10, dim))
    found = {tuple(p) for p in close_pairs(X, tol)}
    D = np.linalg.norm(X[:, None] - X[None], axis=2)
    expected = {(i, j) for i in range(60) for j in range(i + 1, 60) if D[i, j] <= tol}
    assert found == expected


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 6), st.sampled_from([1e-9, 1e-2, 0.1, 0.6]))
def test_near_rows_equal_brute_force(seed, dim, tol):
    from tao_opt.topology.duplicates import near_rows

    rng = np.random.default_rng(seed)
    X = rng.random((50, dim))
    Q = rng.random((20, dim))
    Q[:6] = X[:6] + rng.normal(0, tol / 3, (6, dim))  # some within tol, some just beyond
    D = np.linalg.norm(Q[:, None] - X[None], axis=2)
    np.testing.assert_array_equal(near_rows(Q, X, tol), (D <= tol).any(axis=1))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 20), st.sampled_from([0.0, 1e-9, 1e-2, 0.3]))
def test_near_index_grown_in_batches_equals_brute_force(seed, dim, tol):
    from tao_opt.topology.duplicates import NearIndex

    rng = np.random.default_rng(seed)
    X = rng.random((130, dim))
    X[100:110] = X[:10]  # exact copies
    X[110:120] = X[10:20] + rng.normal(0, tol / 3 + 1e-15, (10, dim))
    index = NearIndex(dim, tol)
    for start in range(0, 130, 50):  # a growing archive, one batch at a time (past the first capacity)
        index.extend(X[start : start + 50])
    held = X[: len(index)]
    Q = np.concatenate([X[:5], rng.random((10, dim)), X[110:115] + 1e-13, rng.random((3, dim))])
    Q[-1] = Q[-2]  # two queries that coincide
    D = np.linalg.norm(Q[:, None] - held[None], axis=2)
    expected = (D <= tol).any(axis=1)
    np.testing.assert_array_equal(index.near(Q), expected)
    DQ = np.linalg.norm(Q[:, None] - Q[None], axis=2)
    earlier = np.array([tol > 0 and (DQ[j, :j] <= tol).any() for j in range(len(Q))])  # as close_pairs: none at 0
    np.testing.assert_array_equal(index.near(Q, within=True), expected | earlier)
    assert index.near(Q, within=True)[-1] == (tol > 0)  # the later of the coinciding pair
