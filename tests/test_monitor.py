"""TopologyMonitor: the per-generation rows (fields, JSON, sparse and noise-less cases, last report/advice)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tao_opt.decisions import Advice, Recommendation
from tao_opt.monitor import ROW_FIELDS, TopologyMonitor
from tao_opt.space import SearchSpace

SPACE2 = SearchSpace.from_bounds([(0, 1)] * 2)


def bowl_data(rng, m=200, dim=2, sigma=0.002, close=40):
    X = np.clip(0.5 + 0.15 * rng.standard_normal((m, dim)), 0, 1)
    rows = rng.choice(m, close, replace=False)
    X = np.vstack([X, np.clip(X[rows] + 1e-4 * rng.standard_normal((close, dim)), 0, 1)])
    y = 1 - np.sum((X - 0.5) ** 2, axis=1) + sigma * rng.standard_normal(X.shape[0])
    return X, y


def test_row_has_every_field_and_is_json():
    rng = np.random.default_rng(0)
    X, y = bowl_data(rng)
    mon = TopologyMonitor()
    row = mon.diagnose(X, y, space=SPACE2, maximize=True, generation=3)
    assert set(ROW_FIELDS) <= set(row)
    json.dumps(row)
    assert row["verdict"] == "analysed"
    assert row["n_points"] == mon.last_report.n_points
    assert row["best_value"] == pytest.approx(float(mon.last_report.y[mon.last_report.best_index]))
    assert row["noise_level"] == pytest.approx(mon.last_report.noise.level)
    assert row["eps"] == pytest.approx(2.0 * row["noise_level"])
    assert row["persistent_exact"] == 1 and row["persistent_erm"] >= 1
    assert row["best_location"] == "interior" and row["best_is_interior"] and row["best_is_persistent_maximum"]
    assert row["recommendation"] == "gradient-ascent"
    assert isinstance(mon.last_advice, Advice) and mon.last_advice == Recommendation.GRADIENT_ASCENT
    assert mon.last_advice.start_points[0] == pytest.approx(list(mon.last_report.X[mon.last_report.best_index]))
    assert row["interior_prominences"][0] >= row["interior_prominences"][-1]


def test_persistent_counts_match_the_report_at_that_eps():
    rng = np.random.default_rng(1)
    X = rng.uniform(0, 1, (300, 2))
    X = np.vstack([X, X[:30] + 1e-4])
    y = np.sin(6 * X[:, 0]) * np.sin(6 * X[:, 1]) + 0.01 * rng.standard_normal(X.shape[0])
    mon = TopologyMonitor(noise_multiple=1.5)
    row = mon.diagnose(X, y, space=SPACE2, maximize=True, generation=0)
    entry = mon.last_report.persistence.at_noise[1.5]
    assert row["persistent_exact"] == entry.exact_interior
    assert row["persistent_erm"] == entry.erm_interior
    assert row["eps"] == pytest.approx(entry.eps)


def test_sparse_archive_skips_the_analysis():
    rng = np.random.default_rng(2)
    X, y = rng.uniform(0, 1, (14, 2)), rng.uniform(0, 1, 14)
    mon = TopologyMonitor()
    row = mon.diagnose(X, y, space=SPACE2, maximize=True, generation=0)
    assert row["verdict"] == "too-sparse" and row["recommendation"] == "continue-ga"
    assert row["n_points"] == 14 and row["min_points"] == 15 and row["persistent_exact"] is None
    assert row["best_value"] == pytest.approx(y.max())
    assert mon.last_report is None
    json.dumps(row)
    row = TopologyMonitor(min_points=10).diagnose(X, y, space=SPACE2, maximize=False, generation=0)
    assert row["verdict"] != "too-sparse" and row["best_value"] == pytest.approx(y.min())


def test_no_close_pairs_waits_unless_a_noise_level_is_given():
    rng = np.random.default_rng(3)
    g = 0.3 + (np.arange(8) + 0.5) / 8 * 0.4
    X = np.array([(a, b) for a in g for b in g]) + rng.uniform(-0.0125, 0.0125, (64, 2))
    y = 1 - np.sum((X - 0.5) ** 2, axis=1) + 0.001 * rng.standard_normal(64)
    row = TopologyMonitor().diagnose(X, y, space=SPACE2, maximize=True, generation=0)
    assert row["verdict"] == "no-noise-level" and row["noise_level"] is None and row["recommendation"] == "continue-ga"
    row = TopologyMonitor(noise_level=0.001).diagnose(X, y, space=SPACE2, maximize=True, generation=0)
    assert row["verdict"] == "analysed" and row["noise_source"] == "user" and row["noise_level"] == 0.001
    assert row["recommendation"] == "gradient-ascent"


def test_rows_are_reproducible():
    rng = np.random.default_rng(4)
    X, y = bowl_data(rng)
    a = TopologyMonitor().diagnose(X, y, space=SPACE2, maximize=True, generation=0)
    b = TopologyMonitor().diagnose(X, y, space=SPACE2, maximize=True, generation=0)
    a.pop("analysis_seconds"), b.pop("analysis_seconds")
    assert a == b


@pytest.mark.parametrize("kw,word", [
    (dict(noise_multiple=-1), "noise_multiple"), (dict(min_points=0), "min_points"),
    (dict(noise_level=-1.0), "noise_level"), (dict(noise_level=float("nan")), "noise_level"), (dict(curve="x"), "curve"), (dict(max_multistart=1), "max_multistart"),
])
def test_rejects_bad_arguments(kw, word):
    with pytest.raises(ValueError, match=word):
        TopologyMonitor(**kw)


def test_rejects_bad_data():
    mon = TopologyMonitor()
    with pytest.raises(ValueError, match="finite"):
        mon.diagnose(np.array([[0.1, np.nan]] * 20), np.zeros(20), space=SPACE2, maximize=True, generation=0)
    with pytest.raises(ValueError, match="shape"):
        mon.diagnose(np.zeros((20, 2)), np.zeros(19), space=SPACE2, maximize=True, generation=0)


def test_depth_only_for_decisive_rows_by_default_and_matches_the_full_analysis():
    from tao_opt.analysis import analyze

    rng = np.random.default_rng(5)
    X, y = bowl_data(rng)
    row = TopologyMonitor().diagnose(X, y, space=SPACE2, maximize=True, generation=0)
    assert row["recommendation"] == "gradient-ascent"
    full = analyze(X, y, bounds=SPACE2, levels=0, compute_mds=False)
    assert full.depth_exact  # 2-D depth is exact, so both must agree
    assert row["depth"] == full.depth and row["depth"] > 10
    assert TopologyMonitor(depth="always").diagnose(X, y, space=SPACE2, maximize=True, generation=0)["depth"] == full.depth
    assert TopologyMonitor(depth="never").diagnose(X, y, space=SPACE2, maximize=True, generation=0)["depth"] is None


def test_depth_skipped_on_continue_ga_rows_unless_always():
    rng = np.random.default_rng(6)
    X = rng.uniform(0, 1, (800, 2))
    X = np.vstack([X, X[:80] + 1e-4])
    y = np.cos(8 * np.pi * (X[:, 0] - 0.125)) + np.cos(8 * np.pi * (X[:, 1] - 0.125))  # 16 interior peaks + 0.01 * rng.standard_normal(X.shape[0])
    row = TopologyMonitor().diagnose(X, y, space=SPACE2, maximize=True, generation=0)
    assert row["recommendation"] == "continue-ga" and row["persistent_exact"] > 5 and row["depth"] is None
    row = TopologyMonitor(depth="always").diagnose(X, y, space=SPACE2, maximize=True, generation=0)
    assert isinstance(row["depth"], int) and row["depth"] >= 1


def test_rejects_an_unknown_depth_mode():
    with pytest.raises(ValueError, match="depth"):
        TopologyMonitor(depth="sometimes")


def test_elite_mean_is_the_mean_of_the_min_points_best_values():
    rng = np.random.default_rng(8)
    X, y = bowl_data(rng)
    row = TopologyMonitor().diagnose(X, y, space=SPACE2, maximize=True, generation=0)
    merged_y = np.asarray(TopologyMonitor().analyze(X, y, space=SPACE2, maximize=True).y)
    assert row["elite_size"] == 15
    assert row["elite_mean"] == pytest.approx(np.sort(y)[-15:].mean(), rel=1e-9)
    assert row["elite_mean"] < row["best_value"] and merged_y.size == y.size
    low = TopologyMonitor().diagnose(X[:10], y[:10], space=SPACE2, maximize=False, generation=0)
    assert low["elite_size"] == 10 and low["elite_mean"] == pytest.approx(y[:10].mean())


def test_noise_free_objective_declared_or_shown_by_exact_repeats():
    rng = np.random.default_rng(3)
    X, _ = bowl_data(rng)
    y = -np.sum((X - 0.4) ** 2, axis=1)
    declared = TopologyMonitor(noise_level=0).diagnose(X, y, space=SPACE2, maximize=True, generation=1)
    assert declared["deterministic"] is True and declared["noise_source"] == "deterministic"
    assert declared["noise_level"] < 1e-8 and declared["replicate_x"] == []
    # an exact repeat of the best point: the objective shows itself noise-free
    b = int(np.argmax(y))
    Xr, yr = np.vstack([X, X[b]]), np.append(y, y[b])
    shown = TopologyMonitor().diagnose(Xr, yr, space=SPACE2, maximize=True, generation=1)
    assert shown["deterministic"] is True and shown["noise_source"] == "deterministic"
    assert 0 < shown["noise_level"] <= 1e-9 * max(abs(y.max()), np.ptp(y)) * 1.0001
    assert shown["replicate_x"] == []


def test_replicates_measure_the_best_point_itself_until_its_repeats_give_the_dof():
    rng = np.random.default_rng(4)
    X, y = bowl_data(rng)
    mon = TopologyMonitor()
    row = mon.diagnose(X, y, space=SPACE2, maximize=True, generation=1)
    b = mon.last_report.best_index
    assert row["replicate_x"] == [pytest.approx(list(mon.last_report.X[b]))]
    # the best point has 1 degree of freedom of its own: 4 are missing, at most N + 1 = 3 a
    # generation, all at the best point (not at its neighbours, where the noise may be larger)
    top = np.argsort(-y)
    Xr = np.vstack([X, X[top[:3]]])
    yr = np.concatenate([y, y[top[:3]] - 0.001 * np.abs(rng.standard_normal(3))])
    row = mon.diagnose(Xr, yr, space=SPACE2, maximize=True, generation=2)
    best = mon.last_report.X[mon.last_report.best_index]
    assert np.allclose(best, X[top[0]])
    assert row["noise_local_dof"] == 3 and row["noise_local_method"] == "repeats near the best"
    assert len(row["replicate_x"]) == 3 and np.allclose(row["replicate_x"], np.tile(best, (3, 1)))
    # once the best point's own repeats give 5 degrees of freedom, the level is theirs and
    # nothing more is asked for
    Xr = np.vstack([X, np.tile(X[top[0]], (5, 1)), X[top[1:3]]])
    yr = np.concatenate([y, y[top[0]] - 0.001 * np.abs(rng.standard_normal(5)), y[top[1:3]] - 0.01])
    row = mon.diagnose(Xr, yr, space=SPACE2, maximize=True, generation=3)
    assert np.allclose(mon.last_report.X[mon.last_report.best_index], X[top[0]])
    assert row["noise_local_dof"] == 5 and row["replicate_x"] == []
    assert row["noise_local_method"] == "repeats at the best point" and row["noise_source"] == "local"
