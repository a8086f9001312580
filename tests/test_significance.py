"""The analysis's quantiles and rank tests, and the GA's Latin hypercube, are scipy.stats's own figures without
importing scipy.stats (about a second of every process's start, most of ``import tao_opt.archive``)."""

import math
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats
from scipy.stats import qmc

from tao_opt.ga.operators import latin_hypercube
from tao_opt.topology.significance import (
    KENDALL_EXACT_MAX,
    chi2_quantile,
    f_quantile,
    kendall_greater,
    theil_sen_slope,
)


@pytest.mark.parametrize("q", [0.5, 0.95, 0.99, 1 - 1e-6])
def test_the_quantiles_are_scipys_to_the_last_bit(q):
    for dof in (1, 2, 3, 5, 10, 2.5, 55):
        assert chi2_quantile(q, dof) == float(stats.chi2.ppf(q, dof))
        for dfd in (1, 3, 7, 100):
            assert f_quantile(q, dof, dfd) == float(stats.f.ppf(q, dof, dfd))


def _samples(rng, n, kind):
    x = rng.random(n)
    y = rng.random(n) + rng.uniform(-1, 1) * x
    if kind == "ties":  # ties in both samples: the tie-corrected normal approximation
        x, y = np.round(x, 1), np.round(y, 1)
    elif kind == "falling":  # nearly every pair discordant: the far tail, p near 1
        y = -x + 1e-4 * rng.random(n)
    elif kind == "rising":  # every pair concordant beyond 33 points: still the exact distribution
        y = x + 1e-4 * rng.random(n)
        y = np.sort(y)[np.argsort(np.argsort(x))]
    return x, y


@pytest.mark.parametrize("kind", ["plain", "ties", "falling", "rising"])
def test_kendall_one_sided_p_value_matches_scipy(kind):
    rng = np.random.default_rng(7)
    checked = exact = 0
    for n in list(range(2, 45)) + [60, 120, 400]:
        for _ in range(4):
            x, y = _samples(rng, n, kind)
            ours = kendall_greater(x, y)
            theirs = float(stats.kendalltau(x, y, alternative="greater").pvalue)
            if math.isnan(theirs):
                assert math.isnan(ours)
                continue
            assert ours == pytest.approx(theirs, rel=1e-12, abs=1e-300), (n, kind)
            checked += 1
            exact += kind != "ties" and n <= KENDALL_EXACT_MAX
    assert checked > 100 and (kind == "ties" or exact > 50)


def test_kendall_edge_cases():
    assert math.isnan(kendall_greater(np.array([1.0]), np.array([2.0])))
    assert math.isnan(kendall_greater(np.ones(5), np.arange(5.0)))  # a constant sample
    assert kendall_greater(np.arange(3.0), np.arange(3.0)) == pytest.approx(1 / 6)  # 1 of 3! orders
    assert kendall_greater(np.arange(3.0), -np.arange(3.0)) == 1.0
    with pytest.raises(ValueError, match="same length"):
        kendall_greater(np.arange(3.0), np.arange(4.0))


def test_theil_sen_slope_is_scipys_to_the_last_bit():
    rng = np.random.default_rng(3)
    for n in (2, 3, 10, 57, 400):
        x = np.round(rng.random(n), 2)  # with ties in x: those pairs have no slope
        y = 0.3 * x + rng.standard_normal(n)
        assert theil_sen_slope(y, x) == float(stats.theilslopes(y, x).slope)
    assert math.isnan(theil_sen_slope(np.arange(3.0), np.ones(3)))


@pytest.mark.parametrize("n,d", [(1, 1), (2, 1), (8, 3), (17, 2), (40, 10), (100, 24)])
def test_latin_hypercube_is_scipys_and_leaves_the_callers_stream_alone(n, d):
    lower, upper = np.linspace(-5, -1, d), np.linspace(2, 9, d)
    for seed in range(5):
        ours_rng, their_rng = np.random.default_rng(seed), np.random.default_rng(seed)
        for _ in range(2):  # a second draw spawns a second child, as scipy does
            ours = latin_hypercube(n, lower, upper, ours_rng)
            theirs = qmc.scale(qmc.LatinHypercube(d=d, rng=their_rng).random(n), lower, upper)
            assert np.array_equal(ours, theirs)
        assert ours_rng.random() == their_rng.random()
    # one point per stratum of width 1/n in every coordinate
    u = (latin_hypercube(n, lower, upper, np.random.default_rng(0)) - lower) / (upper - lower)
    for column in u.T:
        assert sorted(np.floor(column * n).astype(int)) == list(range(n))


def test_a_run_and_the_command_line_never_import_scipy_stats():
    script = (
        "import sys, numpy as np, tao_opt, tao_opt.cli, tao_opt.pipeline\n"
        "rng = np.random.default_rng(0)\n"
        "r = tao_opt.minimize(lambda x: float(np.sum(np.asarray(x) ** 2) + 0.01 * rng.standard_normal()),\n"
        "                     [(-5, 5)] * 2, max_evaluations=120, seed=1, progress=False)\n"
        "print(r.nfev, sorted(m for m in sys.modules if m.startswith('scipy.stats')))\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    nfev, modules = done.stdout.split(" ", 1)
    assert int(nfev) > 0 and modules.strip() == "[]"
