"""The landscape-corrected close-pair noise level (tao_opt.topology.noise.corrected_close_pair_level)
and its use by analyze(noise_estimator="corrected") and the monitor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tao_opt.analysis import analyze
from tao_opt.decisions import Recommendation, recommend
from tao_opt.monitor import TopologyMonitor
from tao_opt.topology.noise import (
    MIN_TREND_PAIRS,
    close_pair_discrepancy,
    corrected_close_pair_level,
    data_diameter,
)


def level_of(sigma: float) -> float:
    """N_L of Gaussian noise: the mean |e1 - e2| of two draws."""
    return 2 * sigma / math.sqrt(math.pi)


def with_close_partners(rng: np.random.Generator, m: int, k: int, dim: int, reach: float) -> np.ndarray:
    """m uniform points in the unit box plus k partners of the first k at distances uniform in (0, reach)."""
    X = rng.random((m, dim))
    u = rng.standard_normal((k, dim))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return np.vstack([X, np.clip(X[:k] + u * rng.uniform(0, reach, (k, 1)), 0, 1)])


def rastrigin_unit(X: np.ndarray) -> np.ndarray:
    Z = 10.24 * X - 5.12
    return -(20 + np.sum(Z**2 - 10 * np.cos(2 * np.pi * Z), axis=1))


@pytest.mark.parametrize("seed", range(6))
def test_steep_linear_landscape_the_paper_level_is_inflated_and_the_corrected_one_recovers_sigma(seed):
    rng = np.random.default_rng(seed)
    X = with_close_partners(rng, 300, 60, 2, 0.007)  # 0.5 % of the diameter (~1.4) is 0.007
    sigma = 0.01
    y = X @ np.array([20.0, 15.0]) + sigma * rng.standard_normal(len(X))
    est = corrected_close_pair_level(X, y, data_diameter(X).value)
    assert est.n_pairs >= 50
    assert est.close_pair_level > 4 * level_of(sigma)  # the slope over the pairs dominates the paper's mean
    assert est.level == pytest.approx(level_of(sigma), rel=0.3)


def test_on_noise_over_a_smooth_bowl_the_corrected_level_stays_with_the_paper_level():
    sigma = 0.01
    ratios, paper = [], []
    for seed in range(8):
        rng = np.random.default_rng(100 + seed)
        X = with_close_partners(rng, 300, 60, 3, 0.008)
        y = -np.sum((X - 0.5) ** 2, axis=1) + sigma * rng.standard_normal(len(X))
        est = corrected_close_pair_level(X, y, data_diameter(X).value)
        ratios.append(est.level / level_of(sigma))
        paper.append(est.close_pair_level / level_of(sigma))
    assert np.median(ratios) == pytest.approx(1.0, abs=0.15)
    assert min(ratios) > 0.6 and max(ratios) < 1.4
    assert np.median(paper) == pytest.approx(1.0, abs=0.15)  # little slope over these pairs: both agree


def test_ripples_below_the_data_spacing_the_paper_level_is_ten_times_the_noise_the_corrected_one_is_not():
    # the test suite's 2-D Rastrigin (sigma 0.1) on 90 scattered points with 30 close partners
    sigma = 0.1
    paper, corrected = [], []
    for seed in range(8):
        rng = np.random.default_rng(200 + seed)
        X = with_close_partners(rng, 90, 30, 2, 0.007)
        y = rastrigin_unit(X) + sigma * rng.standard_normal(len(X))
        est = corrected_close_pair_level(X, y, data_diameter(X).value)
        paper.append(est.close_pair_level / level_of(sigma))
        corrected.append(est.level / level_of(sigma))
    assert np.median(paper) > 8
    assert np.median(corrected) < 2.5


def grid_with_close_partners(rng: np.random.Generator, k: int) -> np.ndarray:
    """A 12 x 12 grid (spacing 1/12, far above 0.5 % of the diameter) plus k close partners."""
    g = (np.arange(12) + 0.5) / 12
    X = np.array([(a, b) for a in g for b in g])
    return np.vstack([X, X[:k] + 0.001 * rng.standard_normal((k, 2))])


def test_fewer_than_the_minimum_close_pairs_give_no_level():
    rng = np.random.default_rng(3)
    X = grid_with_close_partners(rng, MIN_TREND_PAIRS - 1)
    y = X.sum(axis=1) + 0.01 * rng.standard_normal(len(X))
    est = corrected_close_pair_level(X, y, data_diameter(X).value)
    assert est.n_pairs == MIN_TREND_PAIRS - 1
    assert est.level is None
    assert est.close_pair_level == pytest.approx(close_pair_discrepancy(X, y, data_diameter(X).value).level)


@pytest.mark.parametrize("kw", [{"min_pairs": 2}, {"min_pairs": 3.5}, {"alpha": 0}, {"alpha": 1.0}, {"alpha": True}])
def test_rejects_bad_options(kw):
    X = np.random.default_rng(0).random((20, 2))
    with pytest.raises(ValueError):
        corrected_close_pair_level(X, X.sum(axis=1), 1.0, **kw)


def test_analyze_reports_both_levels_and_the_decision_reads_the_corrected_one():
    rng = np.random.default_rng(7)
    X = with_close_partners(rng, 300, 60, 2, 0.007)
    sigma = 0.01
    y = 1 - np.sum((X - 0.5) ** 2, axis=1) + X @ np.array([20.0, 15.0]) + sigma * rng.standard_normal(len(X))
    paper = analyze(X, y, bounds=[(0, 1)] * 2, levels=0, compute_depth=False, compute_mds=False,
                    noise_estimator="close-pairs", noise_scope="global")
    corr = analyze(X, y, bounds=[(0, 1)] * 2, levels=0, compute_depth=False, compute_mds=False,
                   noise_estimator="corrected", noise_multiples=(2.0,), noise_scope="global")
    assert paper.noise.method == "close pairs" and paper.noise.estimator == "close-pairs"
    assert corr.noise.method == "corrected close pairs" and corr.noise.estimator == "corrected"
    assert corr.noise.close_pair_level == pytest.approx(paper.noise.level)
    assert corr.noise.level < 0.5 * paper.noise.level
    assert corr.noise.level == pytest.approx(level_of(sigma), rel=0.35)
    advice = recommend(corr)
    assert advice.figures["noise_source"] == "data"
    assert advice.figures["noise_level"] == pytest.approx(corr.noise.level)


def test_analyze_with_few_close_pairs_has_no_noise_level_for_the_rules():
    rng = np.random.default_rng(8)
    X = grid_with_close_partners(rng, 4)
    y = 1 - np.sum((X - 0.5) ** 2, axis=1) + 0.01 * rng.standard_normal(len(X))
    report = analyze(X, y, bounds=[(0, 1)] * 2, levels=0, compute_depth=False, compute_mds=False,
                     noise_estimator="corrected", noise_scope="global")
    assert report.noise.method == "few close pairs" and report.noise.n_pairs == 4
    assert "fewer than 10" in report.noise.note
    advice = recommend(report)
    assert advice == Recommendation.CONTINUE_GA and advice.figures["noise_source"] == "none"


def test_analyze_rejects_an_unknown_estimator():
    X = np.random.default_rng(0).random((30, 2))
    with pytest.raises(ValueError, match="noise_estimator"):
        analyze(X, X.sum(axis=1), noise_estimator="median")


def test_monitor_row_names_the_method_and_the_pairs():
    rng = np.random.default_rng(9)
    X = with_close_partners(rng, 300, 60, 2, 0.007)
    y = 1 - np.sum((X - 0.5) ** 2, axis=1) + 0.01 * rng.standard_normal(len(X))
    row = TopologyMonitor(noise_estimator="corrected").diagnose(X, y, space=[(0, 1)] * 2, maximize=True,
                                                                  generation=1)
    assert row["noise_method"] == "corrected close pairs" and row["noise_pairs"] >= 50
    assert row["noise_level"] == pytest.approx(level_of(0.01), rel=0.35)
    with pytest.raises(ValueError, match="noise_estimator"):
        TopologyMonitor(noise_estimator="paper")


def test_more_pairs_than_the_cap_are_thinned_evenly_over_the_distances():
    from tao_opt.topology.noise import TREND_MAX_PAIRS

    rng = np.random.default_rng(11)
    X = with_close_partners(rng, 700, 700, 3, 0.008)
    sigma = 0.01
    e = sigma * rng.standard_normal(len(X))
    e[700:] += np.where(np.linalg.norm(X[700:] - X[:700], axis=1) < 0.002, 0.03, 0.0)  # the closest pairs: worse
    y = -np.sum((X - 0.5) ** 2, axis=1) + e
    est = corrected_close_pair_level(X, y, data_diameter(X).value)
    assert est.n_pairs > TREND_MAX_PAIRS
    # the closest pairs alone give more; evenly thinned pairs stay with the mean over all of them
    d = np.linalg.norm(X[700:] - X[:700], axis=1)
    closest = np.sort(d)[:TREND_MAX_PAIRS]
    closest_mean = np.abs(y[700:] - y[:700])[np.argsort(d)[:TREND_MAX_PAIRS]].mean()
    assert closest.max() < 0.0076  # those are close pairs too
    assert closest_mean > 1.15 * est.close_pair_level
    assert est.level == pytest.approx(est.close_pair_level, rel=0.1)


def test_default_analysis_decides_with_the_level_near_the_best_and_reports_both():
    """Heteroscedastic noise (growing with the distance from the optimum): the whole-data level
    is many times the noise at the best point; the default analysis decides with the local one."""
    rng = np.random.default_rng(11)
    X = with_close_partners(rng, 600, 300, 2, 0.004)
    d = np.sqrt(np.sum((X - 0.5) ** 2, axis=1))
    y = 1 - d ** 2 + 0.05 * d * rng.standard_normal(len(X))
    b = int(np.argmax(1 - d ** 2))
    X = np.vstack([X, np.repeat(X[[b]], 4, axis=0)])
    d = np.sqrt(np.sum((X - 0.5) ** 2, axis=1))
    y = np.append(y, 1 - d[-4:] ** 2 + 0.05 * d[-4:] * rng.standard_normal(4))
    report = analyze(X, y, bounds=[(0, 1)] * 2, levels=0, compute_depth=False, compute_mds=False)
    truth = level_of(0.05 * float(d[b]))
    assert report.noise.local_level is not None and report.noise.level == report.noise.local_level
    assert report.noise.method in ("repeats near the best", "close pairs near the best")
    assert report.noise.global_level > 3 * truth  # averaged over all the data
    assert truth / 2 <= report.noise.level <= 2 * truth
