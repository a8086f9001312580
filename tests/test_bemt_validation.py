"""DA4002 static thrust and power (UIUC measurements) against the hover BEMT solver.

The solver runs with the data set's XFOIL polars and geometry as they are; no factor is
fitted to the measurements. At or above 4000 rev/min (Re at 0.75 R above about 5e4) the
thrust coefficient must be within 10 % and the power coefficient within 15 %.
"""

from __future__ import annotations

import numpy as np
import pytest

import bemt


@pytest.fixture(scope="module")
def rows() -> list[bemt.ValidationRow]:
    return bemt.da4002_validation()


def test_all_19_speeds_solved_without_failed_stations(rows):
    assert len(rows) == 19
    assert all(row.n_failed == 0 for row in rows)
    assert all(np.isfinite([row.ct, row.cp]).all() for row in rows)


def test_thrust_and_power_within_tolerance_at_or_above_4000_rpm(rows):
    high = [row for row in rows if row.rpm >= 4000.0]
    assert len(high) == 8
    ct_err = max(abs(row.ct_error_percent) for row in high)
    cp_err = max(abs(row.cp_error_percent) for row in high)
    assert ct_err < 10.0, f"max CT error {ct_err:.1f} % at >= 4000 rpm"
    assert cp_err < 15.0, f"max CP error {cp_err:.1f} % at >= 4000 rpm"
    assert all(row.re_75 > 5e4 for row in high)


def test_thrust_coefficient_rises_with_reynolds_number_like_the_measurement(rows):
    ct = np.array([row.ct for row in rows])
    measured = np.array([row.ct_measured for row in rows])
    # measured CT grows by 11.5 % over the sweep, the model's by more (low-Re XFOIL lift)
    assert measured[-1] / measured[0] == pytest.approx(1.115, abs=0.005)
    assert ct[-1] > ct[0] * 1.2
    assert np.corrcoef(ct, measured)[0, 1] > 0.9
