"""The paper's rotor as a fast BEMT objective: hover figure of merit versus blade twist.

The rotor (eHANG Ghost Drone 3.0 class): two blades, tip radius R = 0.103 m, 6000 rev/min,
hover, sea-level standard air (rho = 1.225 kg/m^3, nu = 1.4607e-5 m^2/s). Sections: NACA 2416
for r/R <= 0.1, A18 for r/R >= 0.2, their coefficients blended linearly in r between
(polars from ``data/polars/*.csv``, made by ``make_polars.py`` with NeuralFoil).

Geometry, with what is approximated:

* **Chord (fixed, approximate).** The paper gives the baseline chord only as a plot; this
  module uses a smooth cubic through c/R = 0.140, 0.205, 0.185, 0.124 at r/R = 0.08, 0.30,
  0.65, 1.00 (maximum 0.211 R near 0.42 R), typical of such rotors, with the tip chord
  0.124 R that gives the paper's tip Reynolds number 5.6e4 at 6000 rev/min. It
  *approximates* the paper's baseline rather than reproducing it.
* **Root.** The lifting blade starts at r/R = 0.08 (hub), where the root loss acts.
* **Twist (the design parameters).** Four twist angles, **degrees**, at r/R = 0, 0.4, 0.7,
  0.95; the twist distribution is the cubic polynomial through those four points (evaluated,
  i.e. extrapolated, up to the tip). Pitch is measured from the plane of rotation.
* **Baseline twist.** A linear twist falling by 20 deg per radius, 24.67 deg at the axis
  (:data:`BASELINE_TWIST_DEG` = 24.67, 16.67, 10.67, 5.67 deg), whose offset was solved (and
  rounded to 0.01 deg) so that the baseline thrust is the paper's 2.15 N at 6000 rev/min.
  Its BEMT figure of merit is 0.678 (the paper's CFD: 0.54 to 0.59; BEMT has no hub, tip
  vortex roll-up or 3-D separation losses, so it reads higher).

The figure of merit is ``FM = T^(3/2) / sqrt(2 rho A) / (Q omega)`` (``A = pi R^2``).

Optional noise imitates pre-converged CFD: each call of :class:`RotorProblem` multiplies
the noise-free FM by ``1 + noise * N(0, 1)`` from its own seeded ``numpy.random.Generator``
(relative level ``noise``, default 0.01, i.e. 1 % of FM; ``noise=0`` turns it off).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

import bemt

N_BLADES = 2
RADIUS = 0.103                      # m
RPM = 6000.0                        # rev/min
ROOT_CUTOUT = 0.08                  # r/R where the lifting blade starts
RHO = bemt.RHO_SEA_LEVEL            # kg/m^3
NU = bemt.NU_SEA_LEVEL              # m^2/s
N_ELEMENTS = 30                     # blade elements (cosine spacing)

#: r/R of the four design twist angles.
TWIST_STATIONS = np.array([0.0, 0.4, 0.7, 0.95])
#: Parameter names (degrees of twist at r/R = 0, 0.4, 0.7, 0.95).
PARAMETER_NAMES = ("twist_0", "twist_40", "twist_70", "twist_95")
#: Chord control points: cubic through (r/R, c/R); approximates the paper's baseline chord.
CHORD_STATIONS = np.array([0.08, 0.30, 0.65, 1.00])
CHORD_OVER_R = np.array([0.140, 0.205, 0.185, 0.124])
#: r/R range of the blend NACA 2416 (inside) -> A18 (outside).
BLEND = (0.1, 0.2)
#: Baseline: linear twist 24.67 - 20 r/R degrees (thrust 2.15 N at 6000 rev/min).
BASELINE_TWIST_DEG = np.array([24.67, 16.67, 10.67, 5.67])
#: Default full width (degrees) of the box around the baseline twist: +-5 deg per parameter.
DEFAULT_BOUNDS_WIDTH_DEG = 10.0

POLAR_DIR = bemt.DATA_DIR / "polars"


class RotorEvaluationError(RuntimeError):
    """The BEMT solution of a twist is not usable (failed stations, T <= 0 ...)."""


def cubic_through(x_nodes: ArrayLike, x: ArrayLike) -> NDArray:
    """Lagrange basis matrix ``L`` (len(x), len(x_nodes)): ``L @ y`` is the polynomial through
    ``(x_nodes, y)`` evaluated at ``x`` (a cubic for four nodes). Raises ValueError for
    repeated nodes."""
    xn, x = np.asarray(x_nodes, dtype=float), np.asarray(x, dtype=float)
    if np.unique(xn).size != xn.size:
        raise ValueError(f"x_nodes must be distinct, got {xn.tolist()}")
    basis = np.ones((x.size, xn.size))
    for j in range(xn.size):
        for m in range(xn.size):
            if m != j:
                basis[:, j] *= (x - xn[m]) / (xn[j] - xn[m])
    return basis


def chord_over_radius(r_over_r: ArrayLike) -> NDArray:
    """Fixed chord distribution c/R at ``r_over_r`` (r/R); see the module docstring."""
    return cubic_through(CHORD_STATIONS, np.atleast_1d(r_over_r)) @ CHORD_OVER_R


def blend_weight_a18(r_over_r: ArrayLike) -> NDArray:
    """Weight of the A18 coefficients: 0 for r/R <= 0.1, 1 for r/R >= 0.2, linear between."""
    x = np.atleast_1d(np.asarray(r_over_r, dtype=float))
    return np.clip((x - BLEND[0]) / (BLEND[1] - BLEND[0]), 0.0, 1.0)


@lru_cache(maxsize=4)
def _polars(folder: str, r_over_r: tuple[float, ...]) -> bemt.StationPolars:
    naca = bemt.read_polar_csv(Path(folder) / "naca2416.csv", "NACA 2416")
    a18 = bemt.read_polar_csv(Path(folder) / "a18.csv", "A18")
    w = blend_weight_a18(np.array(r_over_r))
    return bemt.StationPolars((naca, a18), np.vstack([1.0 - w, w]))


def rotor_blade(twist_deg: ArrayLike = BASELINE_TWIST_DEG, n_elements: int = N_ELEMENTS,
                polar_dir: str | Path = POLAR_DIR) -> bemt.Blade:
    """The rotor's blade with the cubic twist through ``twist_deg`` (4 values, degrees)."""
    r, dr = bemt.element_stations(ROOT_CUTOUT * RADIUS, RADIUS, n_elements)
    x = r / RADIUS
    twist = np.radians(cubic_through(TWIST_STATIONS, x) @ _check_twist(twist_deg))
    polars = _polars(str(polar_dir), tuple(x.tolist()))
    return bemt.Blade(N_BLADES, RADIUS, ROOT_CUTOUT * RADIUS, r, dr,
                      chord_over_radius(x) * RADIUS, twist, polars)


def _check_twist(twist_deg: ArrayLike) -> NDArray:
    t = np.asarray(twist_deg, dtype=float)
    if t.shape != (4,) or not np.all(np.isfinite(t)):
        raise ValueError(f"twist_deg must be 4 finite angles in degrees (r/R = 0, 0.4, 0.7, "
                         f"0.95), got {twist_deg!r}")
    return t


@dataclass(frozen=True)
class RotorPerformance:
    """Hover performance of one twist: thrust (N), torque (N m), power (W), figure of merit,
    and the BEMT station counts (stalled, multiple roots, failed)."""

    twist_deg: tuple[float, float, float, float]
    thrust: float
    torque: float
    power: float
    figure_of_merit: float
    n_stalled: int
    n_multiple: int
    n_failed: int


class RotorModel:
    """Noise-free rotor evaluations; geometry and polars are built once.

    ``rpm`` rev/min, ``n_elements`` blade elements, ``max_failed`` how many failed BEMT
    stations are tolerated before an evaluation is refused.
    """

    def __init__(self, rpm: float = RPM, n_elements: int = N_ELEMENTS, max_failed: int = 0,
                 polar_dir: str | Path = POLAR_DIR) -> None:
        if not (math.isfinite(rpm) and rpm > 0):
            raise ValueError(f"rpm must be a positive number, got {rpm!r}")
        self.omega = bemt.rpm_to_omega(rpm)
        self.max_failed = int(max_failed)
        self._blade = rotor_blade(BASELINE_TWIST_DEG, n_elements, polar_dir)
        self._basis = np.radians(cubic_through(TWIST_STATIONS, self._blade.r / RADIUS))
        # geometry and operating point are fixed: the solver's precomputation is reused
        self._solver = bemt.HoverSolver(self._blade, self.omega, rho=RHO, nu=NU)

    @property
    def blade(self) -> bemt.Blade:
        """The blade (baseline twist); its stations ``r`` (m) are those of every solve."""
        return self._blade

    def twist_distribution(self, twist_deg: ArrayLike) -> NDArray:
        """Twist (radians) at the blade elements for the 4 design angles (degrees)."""
        return self._basis @ _check_twist(twist_deg)

    def solve(self, twist_deg: ArrayLike) -> bemt.HoverSolution:
        """The full BEMT solution for ``twist_deg``."""
        return self._solver.solve(self.twist_distribution(twist_deg))

    def performance(self, twist_deg: ArrayLike) -> RotorPerformance:
        """Thrust, torque, power, FM of ``twist_deg``. Raises RotorEvaluationError when the
        solution is unusable (failed stations, non-positive thrust or power)."""
        sol = self.solve(twist_deg)
        reason = sol.failure(self.max_failed)
        if reason is not None:
            raise RotorEvaluationError(f"twist {np.round(twist_deg, 3).tolist()} deg: {reason}")
        return RotorPerformance(tuple(float(v) for v in twist_deg), sol.thrust, sol.torque,
                                sol.power, sol.figure_of_merit, sol.n_stalled, sol.n_multiple,
                                sol.n_failed)

    def figure_of_merit(self, twist_deg: ArrayLike) -> float:
        """Noise-free FM of ``twist_deg`` (degrees). Raises RotorEvaluationError when invalid."""
        return self.performance(twist_deg).figure_of_merit


@lru_cache(maxsize=1)
def _default_model() -> RotorModel:
    return RotorModel()


def figure_of_merit(twist_deg: ArrayLike) -> float:
    """Noise-free hover FM of the rotor with twist ``twist_deg`` (4 angles, degrees, at r/R =
    0, 0.4, 0.7, 0.95). Raises ValueError for a bad shape, RotorEvaluationError when the
    BEMT solution is unusable."""
    return _default_model().figure_of_merit(twist_deg)


def bounds_around(center_deg: ArrayLike, width_deg: float) -> NDArray:
    """Box ``center +- width/2`` (degrees), shape (4, 2) as ``[[lo, hi], ...]``."""
    if not (math.isfinite(width_deg) and width_deg > 0):
        raise ValueError(f"bounds_width_deg must be a positive number of degrees, got {width_deg!r}")
    c = _check_twist(center_deg)
    return np.column_stack([c - 0.5 * width_deg, c + 0.5 * width_deg])


class RotorProblem:
    """The optimisation problem: maximise the (optionally noisy) FM over the 4 twist angles.

    ``noise``: relative noise level (standard deviation as a fraction of FM, default 0.01;
    0 turns it off). ``seed``: seed of the noise's ``numpy.random.Generator`` (or a
    Generator). ``bounds_width_deg``: full width of the box around the baseline twist, degrees
    (default 10, i.e. +-5 deg). Calling the problem with ``x`` (4 degrees) returns the FM;
    it raises RotorEvaluationError when the solution is unusable and ValueError for a bad
    ``x``. Attributes: ``bounds`` (4, 2) degrees, ``baseline`` (4,) degrees, ``names``,
    ``n_calls``, ``model`` (:class:`RotorModel`).
    """

    def __init__(self, noise: float = 0.01, seed: int | np.random.Generator | None = None,
                 bounds_width_deg: float = DEFAULT_BOUNDS_WIDTH_DEG,
                 model: RotorModel | None = None) -> None:
        if not (math.isfinite(noise) and noise >= 0):
            raise ValueError(f"noise must be a non-negative relative level, got {noise!r}")
        self.noise = float(noise)
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self.model = model or _default_model()
        self.baseline = BASELINE_TWIST_DEG.copy()
        self.bounds = bounds_around(self.baseline, bounds_width_deg)
        self.names = PARAMETER_NAMES
        self.n_calls = 0

    def __call__(self, x: ArrayLike) -> float:
        self.n_calls += 1
        fm = self.model.figure_of_merit(x)
        if self.noise > 0:
            # multiplicative so the noise level is relative, like an under-converged CFD value
            fm *= 1.0 + self.noise * float(self.rng.standard_normal())
        return fm

    def exact(self, x: ArrayLike) -> float:
        """Noise-free FM of ``x`` (degrees); does not consume the noise stream."""
        return self.model.figure_of_merit(x)
