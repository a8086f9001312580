"""Hover BEMT solver and polar tables (examples/bemt.py): numbers against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

import bemt

DA_POLARS = bemt.DA4002_DIR / "polars"


def linear_table(slope: float = 2 * math.pi, cd: float = 0.0, span_deg: float = 20.0,
                 reynolds=(1e4, 1e6)) -> bemt.PolarTable:
    """Thin-airfoil polar ``Cl = slope * alpha`` with constant Cd over +-span_deg."""
    a = np.arange(-span_deg, span_deg + 1e-9, 0.5)
    return bemt.PolarTable.from_samples(
        "linear", [(re, a, slope * np.radians(a), np.full(a.size, cd)) for re in reynolds])


def blade_with(table: bemt.PolarTable, twist: np.ndarray, chord: float = 0.01,
               radius: float = 0.1, root: float = 1e-4) -> bemt.Blade:
    r, dr = bemt.element_stations(root, radius, twist.size)
    return bemt.Blade(2, radius, root, r, dr, np.full(r.size, chord), twist,
                      bemt.StationPolars.single(table, r.size))


# --------------------------------------------------------------------------- polars
def test_table_reproduces_tabulated_values_inside_range():
    table = linear_table(cd=0.012)
    alpha = np.radians([-7.25, 0.0, 3.3, 11.1])
    cl, cd = table.coefficients(alpha, np.array([2e4, 5e4, 3e5, 9e5]))
    np.testing.assert_allclose(cl, 2 * math.pi * alpha, atol=1e-12)
    np.testing.assert_allclose(cd, 0.012, atol=1e-12)


def test_reynolds_interpolation_is_linear_in_log_re_and_clamped():
    a = np.arange(-10, 10.5, 0.5)
    table = bemt.PolarTable.from_samples(
        "two", [(1e4, a, np.full(a.size, 0.2), np.full(a.size, 0.05)),
                (1e6, a, np.full(a.size, 1.0), np.full(a.size, 0.01))])
    cl, cd = table.coefficients(np.zeros(4), np.array([1e5, 1e3, 1e7, 1e4]))
    np.testing.assert_allclose(cl, [0.6, 0.2, 1.0, 0.2], atol=1e-12)   # 1e5 is half-way in ln Re
    np.testing.assert_allclose(cd, [0.03, 0.05, 0.01, 0.05], atol=1e-12)
    assert table.reynolds_clamped(np.array([1e3, 1e5, 1e7])).tolist() == [True, False, True]


def test_viterna_extension_is_continuous_and_reaches_flat_plate():
    table = linear_table(cd=0.02)
    end = math.radians(20.0)
    cl_in, cd_in = table.coefficients(np.array([end]), np.array([5e4]))
    cl_out, cd_out = table.coefficients(np.array([end + math.radians(0.1)]), np.array([5e4]))
    assert abs(cl_out[0] - cl_in[0]) < 0.01 and abs(cd_out[0] - cd_in[0]) < 0.01
    cl90, cd90 = table.coefficients(np.radians([90.0, -90.0, 180.0]), np.full(3, 5e4))
    np.testing.assert_allclose(cl90, [0.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(cd90[:2], bemt.VITERNA_CD_MAX, atol=1e-9)
    assert cd90[2] == pytest.approx(0.02)                              # drag floor at 180 deg
    # odd symmetry of the mirrored extension for this symmetric polar
    cl_p, _ = table.coefficients(np.radians([45.0]), np.array([5e4]))
    cl_m, _ = table.coefficients(np.radians([-45.0]), np.array([5e4]))
    assert cl_p[0] == pytest.approx(-cl_m[0]) and 0.5 < cl_p[0] < 1.5


def test_xfoil_reader_handles_crlf_unsorted_rows_and_gaps():
    re10k, alpha, cl, cd = bemt.read_xfoil_polar(DA_POLARS / "SDA1075_Re10000.pol")
    assert re10k == 1e4
    assert np.all(np.diff(alpha) > 0)                  # sorted (file runs in 4 segments)
    assert alpha[0] == -10.0 and alpha[-1] == 25.0
    re70k, alpha70, _, _ = bemt.read_xfoil_polar(DA_POLARS / "SDA1075_Re70000.pol")
    assert re70k == 7e4 and alpha70.size > 200          # no final newline in that file
    gaps = np.sum(np.diff(alpha70) > 0.1 + 1e-9)
    assert gaps > 0                                     # the missing angles are there
    assert np.all(cd > 0)


def test_stall_angles_of_the_sda1075_tables():
    table = bemt.read_xfoil_polars(sorted(DA_POLARS.glob("*.pol")), "SDA1075")
    assert table.reynolds.tolist()[:2] == [1e4, 2e4] and table.reynolds[-1] == 1e6
    i50 = int(np.nonzero(table.reynolds == 5e4)[0][0])
    # Re 50000: CL 1.2151 at 10.4 deg, 0.7512 at 10.5 deg (README of the data set)
    assert table.stall_pos_deg[i50] == pytest.approx(10.0)


def test_bad_samples_are_refused():
    with pytest.raises(ValueError, match="Re"):
        bemt.PolarTable.from_samples("x", [(-1.0, [0, 1, 2, 3, 4], [0] * 5, [0.01] * 5)])
    with pytest.raises(ValueError, match="repeated"):
        a = np.arange(5.0)
        bemt.PolarTable.from_samples("x", [(1e4, a, a, a), (1e4, a, a, a)])
    with pytest.raises(ValueError, match="weights"):
        bemt.StationPolars((linear_table(),), np.full((1, 3), 0.5))


# --------------------------------------------------------------------------- solver
def uniform_inflow_twist(r: np.ndarray, radius: float, chord: float, omega: float, v: float,
                         slope: float = 2 * math.pi) -> np.ndarray:
    """Twist giving exactly the induced velocity ``v`` everywhere (no losses, no drag):
    sigma Cl cos phi = 4 sin^2 phi with tan phi = v / (omega r)."""
    phi = np.arctan(v / (omega * r))
    sigma = 2 * chord / (2 * math.pi * r)
    return phi + 4 * np.sin(phi) ** 2 / (sigma * np.cos(phi)) / slope


def test_exact_root_and_ideal_figure_of_merit_for_uniform_inflow():
    radius, chord, omega, v, root = 0.1, 0.012, 600.0, 4.0, 0.01
    r, _ = bemt.element_stations(root, radius, 40)
    twist = uniform_inflow_twist(r, radius, chord, omega, v)
    blade = blade_with(linear_table(span_deg=80.0), twist, chord, radius, root)
    sol = bemt.solve_hover(blade, omega, tip_loss=False, root_loss=False)
    np.testing.assert_allclose(sol.phi, np.arctan(v / (omega * r)), atol=1e-8)
    # momentum over the annuli with uniform v: T = 2 rho v^2 pi (R^2 - r0^2), P = T v
    area = math.pi * (radius**2 - root**2)
    assert sol.thrust == pytest.approx(2 * sol.rho * v**2 * area, rel=1e-6)
    assert sol.power == pytest.approx(sol.thrust * v, rel=1e-6)
    assert sol.figure_of_merit == pytest.approx(math.sqrt(1 - (root / radius) ** 2), rel=1e-6)
    assert sol.n_failed == 0 and sol.n_stalled == 0 and sol.failure() is None


def test_blade_element_equals_momentum_thrust_with_losses():
    r, _ = bemt.element_stations(0.01, 0.1, 30)
    blade = blade_with(linear_table(cd=0.015), np.radians(25.0 - 150.0 * r), 0.012, 0.1, 0.01)
    sol = bemt.solve_hover(blade, 700.0)
    v = 700.0 * blade.r * np.tan(sol.phi)
    momentum = 4 * math.pi * blade.r * sol.rho * sol.loss * v * np.abs(v) * blade.dr
    np.testing.assert_allclose(sol.d_thrust, momentum, rtol=1e-7, atol=1e-12)
    assert 0.0 < sol.loss.min() and sol.loss.max() <= 1.0
    assert sol.loss[-1] < 0.3 and sol.loss[len(r) // 2] > 0.95           # tip loss at the tip
    assert 0.0 < sol.figure_of_merit < 1.0


def test_small_angle_limit_matches_leishman_closed_form():
    """Leishman eq. 3.59: lambda = sigma a / 16 (sqrt(1 + 32 theta r / (sigma a)) - 1)."""
    radius, chord, omega = 0.1, 0.005, 600.0
    r, _ = bemt.element_stations(1e-4, radius, 20)
    theta = np.full(r.size, math.radians(3.0))
    sol = bemt.solve_hover(blade_with(linear_table(), theta, chord, radius), omega,
                           tip_loss=False, root_loss=False)
    x, sigma, a = r / radius, 2 * chord / (math.pi * radius), 2 * math.pi
    lam = sigma * a / 16 * (np.sqrt(1 + 32 * theta * x / (sigma * a)) - 1)
    lam_bemt = omega * r * np.tan(sol.phi) / (omega * radius)
    np.testing.assert_allclose(lam_bemt, lam, rtol=0.02)


def stall_table() -> bemt.PolarTable:
    """Lift that drops abruptly at 12 deg and rises again: several inflow solutions."""
    a = np.arange(-10.0, 30.01, 0.1)
    cl = np.where(a <= 12.0, 2 * math.pi * np.radians(a),
                  0.55 + 0.04 * (a - 12.0))
    return bemt.PolarTable.from_samples("stall", [(1e4, a, cl, np.full(a.size, 0.02)),
                                                  (1e6, a, cl, np.full(a.size, 0.02))])


def test_multiple_roots_take_the_smallest_inflow_angle():
    table = stall_table()
    radius, omega, k = 0.1, 600.0, 3
    r, _ = bemt.element_stations(1e-4, radius, 6)
    chord = 0.1 * 2 * math.pi * r[k] / 2                 # solidity 0.1 at station k
    twist = np.radians(np.full(6, 20.0))
    blade = blade_with(table, twist, chord, radius)
    sol = bemt.solve_hover(blade, omega, tip_loss=False, root_loss=False)
    # independent dense scan of g(phi) = sigma Cn - 4 sin^2 phi at station k
    phi = np.linspace(1e-6, math.pi / 2, 200001)
    cl, cd = table.coefficients(twist[k] - phi, np.full(phi.size, 5e4))
    sigma = 2 * chord / (2 * math.pi * blade.r[k])
    g = sigma * (cl * np.cos(phi) - cd * np.sin(phi)) - 4 * np.sin(phi) ** 2
    roots = phi[:-1][np.sign(g[:-1]) != np.sign(g[1:])]
    assert roots.size == 3                              # about 6.9, 7.9 and 9.6 deg
    assert sol.phi[k] == pytest.approx(roots[0], abs=2e-5)
    assert math.degrees(roots[0]) == pytest.approx(6.94, abs=0.01)
    assert sol.multiple[k] and sol.stalled[k]
    assert sol.n_multiple >= 1


def test_negative_pitch_station_pushes_air_up_and_is_flagged():
    blade = blade_with(linear_table(cd=0.01), np.radians(np.full(10, -4.0)))
    sol = bemt.solve_hover(blade, 600.0)
    assert np.all(sol.phi < 0) and sol.thrust < 0
    assert "non-positive thrust" in sol.failure()
    assert math.isnan(sol.figure_of_merit)


def test_no_nan_over_random_twists():
    rng = np.random.default_rng(7)
    table = stall_table()
    for _ in range(30):
        twist = np.radians(rng.uniform(-20.0, 60.0, size=12))
        sol = bemt.solve_hover(blade_with(table, twist, 0.02), 800.0)
        for arr in (sol.phi, sol.alpha, sol.cl, sol.cd, sol.d_thrust, sol.d_torque):
            assert np.all(np.isfinite(arr))
        assert sol.n_failed == 0


def test_input_validation_names_the_argument():
    blade = blade_with(linear_table(), np.radians(np.full(5, 5.0)))
    with pytest.raises(ValueError, match="omega"):
        bemt.solve_hover(blade, -1.0)
    with pytest.raises(ValueError, match="rho"):
        bemt.solve_hover(blade, 100.0, rho=float("nan"))
    with pytest.raises(ValueError, match="max_iter"):
        bemt.solve_hover(blade, 100.0, max_iter=0)
    with pytest.raises(ValueError, match="chord"):
        bemt.Blade(2, 0.1, 1e-4, blade.r, blade.dr, -blade.chord, blade.twist, blade.polars)
    with pytest.raises(ValueError, match="root_radius"):
        bemt.element_stations(0.2, 0.1, 10)


def test_uiuc_coefficients():
    blade = blade_with(linear_table(cd=0.01), np.radians(np.full(10, 8.0)))
    sol = bemt.solve_hover(blade, 2 * math.pi * 100.0)     # n = 100 rev/s
    assert sol.ct_uiuc == pytest.approx(sol.thrust / (sol.rho * 100.0**2 * 0.2**4))
    assert sol.cp_uiuc == pytest.approx(sol.power / (sol.rho * 100.0**3 * 0.2**5))


def test_iteration_limit_flags_unconverged_stations_and_fails_the_solution():
    r, _ = bemt.element_stations(0.01, 0.1, 12)
    blade = blade_with(linear_table(cd=0.015), np.radians(25.0 - 150.0 * r), 0.012, 0.1, 0.01)
    full = bemt.solve_hover(blade, 700.0)
    assert full.n_failed == 0 and 3 <= full.iterations <= 8
    cut = bemt.solve_hover(blade, 700.0, max_iter=1)
    assert cut.iterations == 1 and cut.not_converged.sum() > 0
    assert cut.n_failed == int(cut.not_converged.sum())
    assert "stations failed" in cut.failure()
    assert cut.failure(max_failed=blade.r.size) is None
    # unconverged stations keep the midpoint of their bracket: finite, close to the root
    assert np.all(np.isfinite(cut.phi)) and np.abs(cut.phi - full.phi).max() < math.radians(2.5)


def test_solver_reused_for_many_twists_matches_fresh_solves():
    r, _ = bemt.element_stations(0.01, 0.1, 16)
    blade = blade_with(stall_table(), np.radians(30.0 - 150.0 * r), 0.015, 0.1, 0.01)
    solver = bemt.HoverSolver(blade, 650.0)
    for offset in (-4.0, 0.0, 6.0):
        twist = blade.twist + math.radians(offset)
        again = bemt.solve_hover(blade.with_twist(twist), 650.0)
        np.testing.assert_allclose(solver.solve(twist).phi, again.phi, atol=1e-12)
    with pytest.raises(ValueError, match="twist"):
        solver.solve(np.zeros(3))
