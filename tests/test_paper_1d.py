"""The paper's 1-D example (examples/paper_1d.py): J(b) = exp(-b^2) - (b + 15)/40 sin(2 pi b)."""

from __future__ import annotations

import numpy as np
import pytest

from paper_1d import GLOBAL_MAXIMUM, objective, paper_data
from paper_1d import paper_report as _paper_report

_REPORTS: dict = {}


def paper_report(seed):
    """The example's report, analysed once per seed for this module."""
    if seed not in _REPORTS:
        _REPORTS[seed] = _paper_report(seed)
    return _REPORTS[seed]

SEEDS = [1, 2, 3, 4]


def direct_1d_reading(b: np.ndarray, J: np.ndarray) -> dict[int, str]:
    """The definition read directly in 1-D, without any of the library's code.

    Sort the other samples by distance, count the lower ones before the first
    that is not lower; interior when the count is >= 2 and both sides appear
    among them (global when all M - 1 are lower), one-sided when >= 2 and one side.
    """
    kinds = {}
    for m in range(b.size):
        others = np.delete(np.arange(b.size), m)
        others = others[np.argsort(np.abs(b[others] - b[m]), kind="stable")]
        count = 0
        while count < others.size and J[others[count]] < J[m]:
            count += 1
        if count < 2:
            continue
        sides = set(np.sign(b[others[:count]] - b[m]))
        if len(sides) == 2:
            kinds[m] = "global" if count == b.size - 1 else "local"
        else:
            kinds[m] = "one-sided"
    return kinds


def test_objective_has_its_global_maximum_near_minus_0_22():
    grid = np.linspace(-3, 3, 600_001)
    values = objective(grid)
    assert grid[np.argmax(values)] == pytest.approx(GLOBAL_MAXIMUM, abs=0.01)
    interior_peaks = np.flatnonzero((values[1:-1] > values[:-2]) & (values[1:-1] > values[2:]))
    assert interior_peaks.size == 6


@pytest.mark.parametrize("seed", [0, *SEEDS])
def test_classification_equals_the_direct_reading(seed):
    b, J = paper_data(seed)
    report = paper_report(seed)
    order = np.argsort(report.X[:, 0])  # the cleaned data: same points, maybe another order
    np.testing.assert_allclose(np.sort(b), report.X[order, 0])
    expected = direct_1d_reading(report.X[:, 0], report.y)
    assert {m.index: m.kind for m in report.maxima} == expected
    assert len(expected) >= 5  # the example is not vacuous


@pytest.mark.parametrize("seed", SEEDS)
def test_last_interior_maximum_to_survive_is_the_sample_nearest_the_global_maximum(seed):
    report = paper_report(seed)
    p = report.persistence
    nearest = int(np.argmin(np.abs(report.X[:, 0] - GLOBAL_MAXIMUM)))
    # exact curve: the most prominent interior graph maximum
    interior = {m.index for m in report.maxima if m.interior}
    last_exact = next(int(r) for r in p.peaks if int(r) in interior)
    assert last_exact == nearest
    # ERM curve: the interior maximum that stays interior longest, and the only
    # one left at the smallest eps with exactly one interior maximum
    rows = [m.index for m in report.maxima]
    death = np.where(np.isnan(p.death_eps_interior), np.inf, p.death_eps_interior)
    others = np.delete(death, rows.index(nearest))
    assert death[rows.index(nearest)] > others.max()
    eps_one = p.eps_single_interior_erm
    assert eps_one is not None
    assert [r for r, d in zip(rows, death) if d > eps_one] == [nearest]


@pytest.mark.parametrize("seed", SEEDS)
def test_at_half_the_range_exact_has_no_maximum_and_erm_at_most_one(seed):
    p = paper_report(seed).persistence
    half_range = (p.eps[-1])
    b, J = paper_data(seed)
    assert half_range == pytest.approx((J.max() - J.min()) / 2)
    assert p.exact[-1] == 0
    assert p.erm_interior[-1] + p.erm_one_sided[-1] <= 1
    assert p.erm_converged.all()


def test_paper_profile_reproduces_the_paper_figures_with_seed_1():
    from paper_1d import erm_figures

    report = _paper_report(1, profile="paper")
    p = report.persistence
    assert p.erm_step == "paper" and p.erm_converged.all()
    best = report.X[report.best_index, 0]
    assert best == pytest.approx(GLOBAL_MAXIMUM, abs=0.08)  # the sample nearest the global maximum
    one, none = erm_figures(report)
    assert one == pytest.approx(0.45, abs=0.02)  # the paper: one maximum from eps near 0.45
    assert 0.5 <= none <= 0.65  # the paper: none from near 0.55 (grid step 0.016)
    # the one maximum left is the global one
    assert [m.index for m in report.persistent_maxima(one, curve="erm")] == [report.best_index]
    assert p.erm_interior[p.eps == one] == 1 and p.erm_one_sided[p.eps == one] == 0

