"""The paper's rotor (examples/rotor_model.py): geometry, baseline, FM, noise, bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest

import bemt
import rotor_model as rm

#: A better twist found by a noise-free Powell search in the default box (degrees).
IMPROVED = np.array([29.67, 17.96, 13.96, 10.67])


@pytest.fixture(scope="module")
def model() -> rm.RotorModel:
    return rm.RotorModel()


def test_cubic_twist_passes_through_the_four_design_values(model):
    basis = rm.cubic_through(rm.TWIST_STATIONS, rm.TWIST_STATIONS)
    np.testing.assert_allclose(basis, np.eye(4), atol=1e-12)
    values = np.array([30.0, 12.0, 9.0, 4.0])
    # a cubic is reproduced exactly: check one off-node value against numpy's polyfit
    coeffs = np.polyfit(rm.TWIST_STATIONS, values, 3)
    x = model.blade.r / rm.RADIUS
    np.testing.assert_allclose(np.degrees(model.twist_distribution(values)),
                               np.polyval(coeffs, x), atol=1e-9)


def test_chord_blend_and_tip_reynolds_number():
    assert rm.chord_over_radius(1.0)[0] == pytest.approx(0.124)
    assert rm.chord_over_radius(np.linspace(0.08, 1, 50)).max() == pytest.approx(0.211, abs=0.002)
    np.testing.assert_allclose(rm.blend_weight_a18([0.05, 0.1, 0.15, 0.2, 0.9]),
                               [0, 0, 0.5, 1, 1])
    omega = bemt.rpm_to_omega(rm.RPM)
    tip_re = omega * rm.RADIUS * 0.124 * rm.RADIUS / rm.NU
    assert tip_re == pytest.approx(5.6e4, rel=0.02)


def test_baseline_thrust_and_figure_of_merit(model):
    perf = model.performance(rm.BASELINE_TWIST_DEG)
    assert perf.thrust == pytest.approx(2.15, abs=0.01)
    assert perf.figure_of_merit == pytest.approx(0.678, abs=0.002)
    assert perf.n_failed == 0 and perf.n_stalled == 0
    # FM definition T^1.5 / sqrt(2 rho A) / (Q omega)
    fm = perf.thrust**1.5 / math.sqrt(2 * rm.RHO * math.pi * rm.RADIUS**2) / (
        perf.torque * bemt.rpm_to_omega(rm.RPM))
    assert perf.figure_of_merit == pytest.approx(fm, rel=1e-12)
    assert rm.figure_of_merit(rm.BASELINE_TWIST_DEG) == pytest.approx(perf.figure_of_merit)


def test_a_better_twist_exists_inside_the_default_box(model):
    problem = rm.RotorProblem(noise=0.0)
    lo, hi = problem.bounds.T
    assert np.all(IMPROVED >= lo - 1e-9) and np.all(IMPROVED <= hi + 1e-9)
    gain = model.figure_of_merit(IMPROVED) / model.figure_of_merit(rm.BASELINE_TWIST_DEG) - 1
    assert gain == pytest.approx(0.100, abs=0.005)


def test_bounds_are_baseline_plus_minus_half_width():
    problem = rm.RotorProblem(bounds_width_deg=6.0)
    np.testing.assert_allclose(problem.bounds[:, 0], rm.BASELINE_TWIST_DEG - 3.0)
    np.testing.assert_allclose(problem.bounds[:, 1], rm.BASELINE_TWIST_DEG + 3.0)
    np.testing.assert_allclose(problem.baseline, rm.BASELINE_TWIST_DEG)
    assert problem.names == ("twist_0", "twist_40", "twist_70", "twist_95")
    with pytest.raises(ValueError, match="bounds_width_deg"):
        rm.RotorProblem(bounds_width_deg=0.0)


def test_noise_is_seeded_relative_and_can_be_switched_off():
    exact = rm.figure_of_merit(rm.BASELINE_TWIST_DEG)
    assert rm.RotorProblem(noise=0.0)(rm.BASELINE_TWIST_DEG) == exact
    a = rm.RotorProblem(noise=0.01, seed=3)
    b = rm.RotorProblem(noise=0.01, seed=3)
    va = np.array([a(rm.BASELINE_TWIST_DEG) for _ in range(200)])
    vb = np.array([b(rm.BASELINE_TWIST_DEG) for _ in range(200)])
    np.testing.assert_array_equal(va, vb)
    rel = va / exact - 1.0
    assert 0.008 < rel.std() < 0.012 and abs(rel.mean()) < 0.002
    assert a.n_calls == 200
    other = rm.RotorProblem(noise=0.01, seed=4)(rm.BASELINE_TWIST_DEG)
    assert other != va[0]
    with pytest.raises(ValueError, match="noise"):
        rm.RotorProblem(noise=-0.1)


def test_invalid_inputs_and_unusable_solutions_raise():
    problem = rm.RotorProblem(noise=0.0)
    with pytest.raises(ValueError, match="twist_deg"):
        problem(np.zeros(3))
    with pytest.raises(ValueError, match="twist_deg"):
        problem([1.0, 2.0, float("nan"), 3.0])
    with pytest.raises(rm.RotorEvaluationError, match="non-positive thrust"):
        problem(np.full(4, -15.0))


def test_no_nan_and_finite_fm_over_the_default_box():
    problem = rm.RotorProblem(noise=0.0)
    rng = np.random.default_rng(11)
    lo, hi = problem.bounds.T
    values = [problem(rng.uniform(lo, hi)) for _ in range(40)]
    assert np.all(np.isfinite(values))
    assert 0.55 < min(values) and max(values) < 0.78
