"""Benchmark families for the stop-rule suite: seeded landscapes x noise models (pure numpy).

Every problem is a minimisation of ``f(x) >= f*`` over the box ``[-5, 5]^N`` with
a known optimum ``x*`` drawn per seed inside ``[-4, 4]^N``. Each landscape
``g`` (``g(x*) = 0``) is normalised by ``S``, its mean excess over the cube
``x* + [-1, 1]^N`` (a fixed 2,000-point sample per problem), and offset so that

    f(x) = 1 + g(x) / S,    f* = 1,

so that one noise level means the same thing on every landscape (the typical
range near the optimum is 1) and multiplicative noise is defined everywhere
(``f >= 1 > 0``) and does not vanish at the optimum, as for pre-converged CFD
whose noise scales with the loads. Landscapes:

* ``sphere``: ``|x - x*|^2`` (unimodal).
* ``ellipsoid``: ``sum_i l_i (Q (x - x*))_i^2``, ``l`` log-spaced from 1 to a
  condition number drawn log-uniformly in [1e3, 1e4], ``Q`` a random rotation (unimodal).
* ``rosenbrock``: ``sum_i 100 (z_{i+1} - z_i^2)^2 + (1 - z_i)^2`` with
  ``z = Q (x - x*) + 1`` (a rotated curved valley; tagged unimodal, though from
  4-D on it has one shallow local minimum near ``z_1 = -1``).
* ``peaks``: ``P* - sum_k h_k exp(-|x - c_k|^2 / (2 w_k^2))`` with 12 Gaussian
  peaks, centres in ``[-4, 4]^N`` at least ``2.5 max(w_j, w_k)`` apart; the
  global peak (height 1, width ``r``, centre ``x*`` before polishing) is not
  the widest: a decoy of height 0.85 has width ``1.3 r``; the other ten have
  heights U(0.3, 0.75) and widths U(0.35, 0.8) r, ``r = sqrt(N / 2)``.
  ``P*`` and ``x*`` come from polishing (BFGS) from every centre; the draw is
  repeated until the global peak's polished point is the lowest by >= 0.05 (multimodal).
* ``rugged``: shifted Rastrigin ``sum_i z_i^2 + A (1 - cos(2 pi z_i))``,
  ``z = x - x*``, ``A = 1`` (cells of width 1, neighbour minima ``g ~ 1`` per
  coordinate, barrier 2.25: the global basin is findable; multimodal).

Noise models (``Z`` standard normal, one draw per evaluation; tag in brackets):

* ``none`` [none]; ``additive``: ``f + 0.02 Z`` [moderate]; for the second unseen check only: ``additive-high``
  ``f + 0.2 Z`` and ``linear-high`` ``f (1 + 0.1 Z)`` [high], ``additive-low`` ``f + 0.001 Z`` [low];
* ``lognormal-moderate``: ``f exp(0.01 Z)`` [moderate]; ``lognormal-severe``: ``f exp(Z)`` [severe];
* ``linear``: ``f (1 + 0.03 Z)`` [moderate];
* ``distance``: ``f + 0.05 |x - x*| Z`` (growing with the distance, zero at x*) [moderate];
* ``frozen``: ``f (1 + 0.03 Z(x))`` with ``Z(x)`` a fixed pseudo-random function of the point
  (seeded by its bytes): a deterministic objective whose repeats agree exactly but whose nearby
  points differ as under the ``linear`` noise, like a converged CFD run's discretisation noise
  [moderate].

``Problem.true_noise_level(x)`` is the mean absolute difference of two
independent evaluations at ``x`` (what tao-opt's N_L estimates), exact for every
model (for ``frozen``: of two distinct nearby points): ``2 s / sqrt(pi)`` for Gaussian noise of standard deviation ``s``, and
``2 f exp(b^2 / 2) erf(b / 2)`` for ``f exp(b Z)`` (the lognormal's Gini mean difference).

Families (:data:`FAMILIES`, 10 landscape x noise pairs covering every landscape
and every noise model) are run at N = 2, 5, 10 with B = 250 (N + 1);
:data:`TUNING_FAMILIES` (3 of 10) are the only ones a tuning may look at.

:class:`Objective` makes the noise reproducible with common random numbers: the ``k``-th
evaluation of a point ``x`` in stream ``s`` draws its ``Z`` from a generator seeded by
(problem, seed, s, crc32 of x's bytes, k), so two methods of one stream that evaluate the same
points see the same noise whatever the order (``common=False``: evaluation ``i`` in call order
draws from blocks seeded by (problem, seed, s, i // 1024)).
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy import optimize

__all__ = [
    "LANDSCAPES", "NOISE_MODELS", "FAMILIES", "TUNING_FAMILIES", "OFF_SUITE_FAMILIES", "DIMS", "BOX", "NoiseModel", "Family",
    "UNSEEN_FAMILIES", "UNSEEN_LANDSCAPES", "SECOND_UNSEEN_FAMILIES", "SECOND_UNSEEN_LANDSCAPES", "UNSEEN_NOISE_MODELS", "FROZEN_FAMILIES", "KNOWN_FAMILIES", "Problem", "Objective", "budget", "make_problem",
]

BOX = 5.0  # the box is [-BOX, BOX]^N
INNER = 4.0  # optima are drawn in [-INNER, INNER]^N
DIMS = (2, 5, 10)
LANDSCAPES = ("sphere", "ellipsoid", "rosenbrock", "peaks", "rugged")
#: landscapes of :data:`UNSEEN_FAMILIES` only: never looked at by a tuning, nor by the suite's own report
UNSEEN_LANDSCAPES = ("quartic", "cone", "ackley", "styblinski")
#: landscapes of :data:`SECOND_UNSEEN_FAMILIES` only, added after every default was chosen (never tune here)
SECOND_UNSEEN_LANDSCAPES = ("diffpowers", "sharpridge", "levy", "griewank")
#: noise models of :data:`SECOND_UNSEEN_FAMILIES` only: levels no tuning saw
UNSEEN_NOISE_MODELS = ("additive-high", "additive-low", "linear-high")
_KIND = {"sphere": "unimodal", "ellipsoid": "unimodal", "rosenbrock": "unimodal", "peaks": "multimodal", "rugged": "multimodal",
         "quartic": "unimodal", "cone": "unimodal", "ackley": "multimodal", "styblinski": "multimodal",
         "diffpowers": "unimodal", "sharpridge": "unimodal", "levy": "multimodal", "griewank": "multimodal"}
STYBLINSKI_MIN = -2.903534027771178  # the Styblinski-Tang minimiser per coordinate (its other minimum: 2.7468)
_STYBLINSKI_LOW = STYBLINSKI_MIN**4 - 16.0 * STYBLINSKI_MIN**2 + 5.0 * STYBLINSKI_MIN  # its value there
_NORMALISATION_SAMPLE = 2000
_BLOCK = 1024  # noise draws per seeded block of an Objective's stream
PEAK_WIDTHS = (1.0, 1.3)  # widths of the global peak and of the widest (decoy) peak, in units of sqrt(N / 2)


def budget(dim: int) -> int:
    """The evaluation budget B = 250 (N + 1)."""
    return 250 * (int(dim) + 1)


def _key(text: str) -> int:
    return zlib.crc32(text.encode())


# ---------------------------------------------------------------------------------------------- noise


@dataclass(frozen=True)
class NoiseModel:
    """One noise model: ``kind`` in none/additive/lognormal/linear/distance/frozen, its parameter, and its tag."""

    name: str
    kind: str
    level: float
    tag: str

    def sd(self, f: np.ndarray, dist: np.ndarray) -> np.ndarray:
        """Standard deviation of the Gaussian noise for the Gaussian kinds (not lognormal)."""
        if self.kind == "none":
            return np.zeros_like(f)
        if self.kind == "additive":
            return np.full_like(f, self.level)
        if self.kind in ("linear", "frozen"):
            return np.abs(f) * self.level
        if self.kind == "distance":
            return self.level * dist
        raise ValueError(f"sd is not defined for noise kind {self.kind!r}")

    def apply(self, f: np.ndarray, dist: np.ndarray, z: np.ndarray) -> np.ndarray:
        """The noisy value(s) from the true value(s) ``f``, distance(s) to x*, and standard normal draw(s) ``z``."""
        if self.kind == "lognormal":
            return f * np.exp(self.level * z)
        return f + self.sd(f, dist) * z

    def value(self, f: float, dist: float, z: float) -> float:
        """:meth:`apply` for one evaluation, in floats (the fast path of :class:`Objective`)."""
        kind = self.kind
        if kind == "none":
            return f
        if kind == "lognormal":
            return f * math.exp(self.level * z)
        if kind == "additive":
            return f + self.level * z
        if kind in ("linear", "frozen"):
            return f + abs(f) * self.level * z
        return f + self.level * dist * z

    def mean_sd(self, f: float, dist: float) -> tuple[float, float]:
        """Exact mean and standard deviation of one noisy evaluation."""
        if self.kind == "lognormal":
            b2 = self.level**2
            return f * math.exp(b2 / 2), abs(f) * math.sqrt((math.exp(b2) - 1) * math.exp(b2))
        return f, float(self.sd(np.asarray(float(f)), np.asarray(float(dist))))

    def mean_abs_difference(self, f: float, dist: float) -> float:
        """E|Y1 - Y2| for two independent evaluations (tao-opt's N_L)."""
        if self.kind == "lognormal":
            b = self.level
            return 2.0 * abs(f) * math.exp(b * b / 2) * math.erf(b / 2)
        return 2.0 * float(self.sd(np.asarray(float(f)), np.asarray(float(dist)))) / math.sqrt(math.pi)


NOISE_MODELS: dict[str, NoiseModel] = {
    m.name: m
    for m in (
        NoiseModel("none", "none", 0.0, "none"),
        NoiseModel("additive", "additive", 0.02, "moderate"),
        NoiseModel("lognormal-moderate", "lognormal", 0.01, "moderate"),
        NoiseModel("lognormal-severe", "lognormal", 1.0, "severe"),
        NoiseModel("linear", "linear", 0.03, "moderate"),
        NoiseModel("distance", "distance", 0.05, "moderate"),
        NoiseModel("frozen", "frozen", 0.03, "moderate"),
        # levels outside the suite's, for the second unseen check only
        NoiseModel("additive-high", "additive", 0.2, "high"),
        NoiseModel("additive-low", "additive", 0.001, "low"),
        NoiseModel("linear-high", "linear", 0.1, "high"),
    )
}


@dataclass(frozen=True)
class Family:
    """A landscape under a noise model."""

    name: str
    landscape: str
    noise: str

    @property
    def kind(self) -> str:
        return _KIND[self.landscape]

    @property
    def noise_tag(self) -> str:
        return NOISE_MODELS[self.noise].tag


def _by_name(*families: Family) -> dict[str, Family]:
    return {fam.name: fam for fam in families}


FAMILIES: dict[str, Family] = _by_name(
    Family("sphere-none", "sphere", "none"),
    Family("sphere-distance", "sphere", "distance"),
    Family("sphere-lognormal-severe", "sphere", "lognormal-severe"),
    Family("ellipsoid-linear", "ellipsoid", "linear"),
    Family("rosenbrock-none", "rosenbrock", "none"),
    Family("rosenbrock-lognormal", "rosenbrock", "lognormal-moderate"),
    Family("peaks-additive", "peaks", "additive"),
    Family("peaks-lognormal", "peaks", "lognormal-moderate"),
    Family("rugged-additive", "rugged", "additive"),
    Family("rugged-none", "rugged", "none"),
)

# the families a tuning may look at (about a third); the others are held out for reporting only
TUNING_FAMILIES = ("sphere-distance", "rosenbrock-lognormal", "peaks-additive")

# pairs outside the suite, for tuning only (never in its report): a landscape of the suite under another
# noise model, so that a rule tuned here meets the suite's own pairs unseen
OFF_SUITE_FAMILIES: dict[str, Family] = _by_name(
    Family("ellipsoid-additive", "ellipsoid", "additive"),
    Family("ellipsoid-none", "ellipsoid", "none"),
    Family("peaks-linear", "peaks", "linear"),
    Family("peaks-none", "peaks", "none"),
    Family("ellipsoid-frozen", "ellipsoid", "frozen"),
    Family("peaks-frozen", "peaks", "frozen"),
    # the second unseen check's high noise level on landscapes it does not have, for tuning at that level
    Family("ellipsoid-additive-high", "ellipsoid", "additive-high"),
    Family("rugged-additive-high", "rugged", "additive-high"),
)

# deterministic objectives with discretisation-like noise (repeats agree exactly, nearby points do not), for a
# report on landscapes whose frozen variant no tuning looked at (the tuning-only ones above are ellipsoid and peaks)
FROZEN_FAMILIES: dict[str, Family] = _by_name(
    Family("sphere-frozen", "sphere", "frozen"),
    Family("rosenbrock-frozen", "rosenbrock", "frozen"),
    Family("rugged-frozen", "rugged", "frozen"),
    Family("quartic-frozen", "quartic", "frozen"),
    Family("cone-frozen", "cone", "frozen"),
    Family("styblinski-frozen", "styblinski", "frozen"),
)

# landscapes outside the suite and outside every tuning, for a check on what nobody tuned on (never tune here):
# a non-quadratic bottom (quartic), a non-smooth one (cone), a funnel of many cells (Ackley), and a
# deceptive separable one whose second minimum per coordinate may lie in the box (Styblinski-Tang)
UNSEEN_FAMILIES: dict[str, Family] = _by_name(
    Family("quartic-lognormal", "quartic", "lognormal-moderate"),
    Family("quartic-none", "quartic", "none"),
    Family("cone-linear", "cone", "linear"),
    Family("cone-none", "cone", "none"),
    Family("ackley-lognormal", "ackley", "lognormal-moderate"),
    Family("ackley-none", "ackley", "none"),
    Family("styblinski-linear", "styblinski", "linear"),
    Family("styblinski-none", "styblinski", "none"),
)

# a second check on landscapes nobody tuned on, written after every default of the stop rules was chosen:
# a flat-bottomed bowl whose powers differ by axis (different powers), a non-smooth ridge (sharp ridge), a
# multimodal landscape of wide cells (Levy) and a product of cosines over a shallow bowl (Griewank type)
SECOND_UNSEEN_FAMILIES: dict[str, Family] = _by_name(
    Family("diffpowers-lognormal", "diffpowers", "lognormal-moderate"),
    Family("diffpowers-none", "diffpowers", "none"),
    Family("sharpridge-additive", "sharpridge", "additive"),
    Family("levy-distance", "levy", "distance"),
    Family("levy-none", "levy", "none"),
    Family("griewank-linear", "griewank", "linear"),
    # noise levels no tuning saw (10 times the suite's, and a twentieth of it), on landscapes old and new
    Family("sphere-additive-high", "sphere", "additive-high"),
    Family("ellipsoid-additive-low", "ellipsoid", "additive-low"),
    Family("peaks-additive-high", "peaks", "additive-high"),
    Family("rosenbrock-linear-high", "rosenbrock", "linear-high"),
    Family("levy-additive-low", "levy", "additive-low"),
    Family("sharpridge-linear-high", "sharpridge", "linear-high"),
)

# every family make_problem builds: the suite's, the tuning-only pairs and the unseen checks'
KNOWN_FAMILIES: dict[str, Family] = {**FAMILIES, **OFF_SUITE_FAMILIES, **UNSEEN_FAMILIES, **FROZEN_FAMILIES,
                                     **SECOND_UNSEEN_FAMILIES}


# ---------------------------------------------------------------------------------------------- landscapes


def _rotation(rng: np.random.Generator, n: int) -> np.ndarray:
    q, r = np.linalg.qr(rng.standard_normal((n, n)))
    return q * np.sign(np.diag(r))


def _log_spaced(top: float, n: int) -> np.ndarray:
    """``n`` weights log-spaced from 1 to ``top``."""
    return top ** (np.arange(n) / max(n - 1, 1))


def _weighted_powers(
    x_opt: np.ndarray, q: np.ndarray, weights: np.ndarray, power: int
) -> Callable[[np.ndarray], np.ndarray]:
    """``sum_i w_i (Q (x - x*))_i^power`` of each row: the ellipsoid (2), the quartic (4) and, under a
    root, the cone."""
    return lambda X: ((((X - x_opt) @ q.T) ** power) * weights).sum(axis=1)


def _rows(x: np.ndarray) -> np.ndarray:
    return np.atleast_2d(np.asarray(x, dtype=float))


class _Peaks:
    """``sum_k h_k exp(-|x - c_k|^2 / (2 w_k^2))`` and its gradient."""

    def __init__(self, centres: np.ndarray, heights: np.ndarray, widths: np.ndarray) -> None:
        self.centres, self.heights, self.widths = centres, heights, widths

    def value(self, X: np.ndarray) -> np.ndarray:
        d2 = ((X[:, None, :] - self.centres[None, :, :]) ** 2).sum(axis=2)
        return (self.heights * np.exp(-d2 / (2 * self.widths**2))).sum(axis=1)

    def neg_and_grad(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        diff = x[None, :] - self.centres
        terms = self.heights * np.exp(-(diff**2).sum(axis=1) / (2 * self.widths**2))
        grad = (terms[:, None] * diff / self.widths[:, None] ** 2).sum(axis=0)  # gradient of -sum
        return -float(terms.sum()), grad


def _make_peaks(rng: np.random.Generator, n: int) -> tuple[Callable[[np.ndarray], np.ndarray], np.ndarray, dict]:
    r = math.sqrt(n / 2)
    n_peaks = 12
    for _attempt in range(200):
        heights = np.concatenate([[1.0, 0.85], rng.uniform(0.3, 0.75, n_peaks - 2)])
        widths = np.concatenate([[PEAK_WIDTHS[0] * r, PEAK_WIDTHS[1] * r], rng.uniform(0.35, 0.8, n_peaks - 2) * r])
        centres = np.empty((n_peaks, n))
        ok = True
        for k in range(n_peaks):  # sequential placement with the separation rule
            for _try in range(500):
                c = rng.uniform(-INNER, INNER, n)
                if all(np.linalg.norm(c - centres[j]) >= 2.5 * max(widths[j], widths[k]) for j in range(k)):
                    centres[k] = c
                    break
            else:
                ok = False
                break
        if not ok:
            continue
        peaks = _Peaks(centres, heights, widths)
        polished = []
        for c in centres:
            res = optimize.minimize(peaks.neg_and_grad, c, jac=True, method="BFGS", options={"gtol": 1e-10, "maxiter": 2000})
            polished.append((res.fun, res.x))
        values = np.array([p[0] for p in polished])
        best = int(np.argmin(values))
        second = np.partition(values, 1)[1]
        x_opt = polished[best][1]
        nearest = int(np.argmin(np.linalg.norm(centres - x_opt, axis=1)))
        # the designated peak must hold the global minimum, clearly, inside the inner box
        if nearest == 0 and second - values[best] >= 0.05 and np.all(np.abs(x_opt) <= INNER + 0.5):
            p_star = -float(values[best])
            info = {"centres": centres, "heights": heights, "widths": widths, "p_star": p_star}
            return (lambda X: p_star - peaks.value(X)), x_opt, info
    raise RuntimeError(f"no peaks landscape met the construction rules in 200 attempts (N={n})")


@dataclass
class Problem:
    """One seeded problem: ``f_true``, ``f_noisy``, the optimum and the box (minimisation).

    Attributes:
        family, landscape, noise: names; ``kind`` unimodal/multimodal; ``noise_tag`` none/moderate/severe.
        dim, seed: the dimension N and the seed that drew the landscape.
        x_opt, f_opt: the global minimiser and the minimum (``f_opt`` = 1).
        lower, upper: the box ``[-5, 5]^N``.
        scale: ``S``, the normalisation of the raw landscape.
        params: the drawn parameters (rotation, condition, peaks...), for inspection.
    """

    family: str
    landscape: str
    noise: str
    kind: str
    noise_tag: str
    dim: int
    seed: int
    x_opt: np.ndarray
    f_opt: float
    lower: np.ndarray
    upper: np.ndarray
    scale: float
    _raw: Callable[[np.ndarray], np.ndarray] = field(repr=False)
    params: dict = field(default_factory=dict, repr=False)

    @property
    def bounds(self) -> list[tuple[float, float]]:
        return [(float(lo), float(hi)) for lo, hi in zip(self.lower, self.upper)]

    @property
    def noise_model(self) -> NoiseModel:
        return self._model

    def __post_init__(self) -> None:
        self._model = NOISE_MODELS[self.noise]

    def f_true(self, x: np.ndarray) -> float | np.ndarray:
        """Noise-free value at one point (float) or at each row of a 2-D array."""
        X = _rows(x)
        values = 1.0 + self._raw(X) / self.scale
        return float(values[0]) if np.ndim(x) == 1 else values

    def _dist(self, x: np.ndarray) -> float:
        d = np.asarray(x, dtype=float) - self.x_opt
        return math.sqrt(float(d @ d))

    def f_noisy(self, x: np.ndarray, rng: np.random.Generator) -> float:
        """One noisy evaluation at ``x`` (a 1-D array), its standard normal draw taken from ``rng``."""
        return self.noisy_from_z(x, float(rng.standard_normal()))

    def noisy_from_z(self, x: np.ndarray, z: float) -> float:
        """The noisy evaluation at ``x`` for a given standard normal draw ``z`` (what :class:`Objective` uses)."""
        x = np.asarray(x, dtype=float)
        f = 1.0 + float(self._raw(x[None, :])[0]) / self.scale
        model = self.noise_model
        dist = self._dist(x) if model.kind == "distance" else 0.0
        return model.value(f, dist, z)

    def true_noise_level(self, x: np.ndarray) -> float:
        """Mean absolute difference of two independent noisy evaluations at ``x`` (exact)."""
        return self.noise_model.mean_abs_difference(float(self.f_true(x)), self._dist(x))

    def loss(self, x: np.ndarray) -> float:
        """Noise-free loss ``f_true(x) - f_opt`` (>= 0; clipped at 0 against polishing round-off)."""
        return max(0.0, float(self.f_true(x)) - self.f_opt)


def make_problem(family: str, dim: int, seed: int) -> Problem:
    """The problem of ``family`` (a key of :data:`FAMILIES`) in ``dim`` dimensions for ``seed``.

    The landscape's parameters depend on (landscape, dim, seed) only, so the same
    seed gives the same landscape under every noise model.

    Raises:
        KeyError: unknown family. ValueError: ``dim`` < 1.
    """
    if family not in KNOWN_FAMILIES:
        raise KeyError(f"unknown family {family!r}; choose from {sorted(KNOWN_FAMILIES)}")
    if int(dim) != dim or dim < 1:
        raise ValueError(f"dim must be an integer >= 1, got {dim!r}")
    fam = KNOWN_FAMILIES[family]
    n = int(dim)
    rng = np.random.default_rng([_key(fam.landscape), n, int(seed)])
    params: dict = {}
    if fam.landscape == "peaks":
        raw, x_opt, params = _make_peaks(rng, n)
    else:
        x_opt = rng.uniform(-INNER, INNER, n)
        if fam.landscape == "sphere":
            raw = lambda X: ((X - x_opt) ** 2).sum(axis=1)  # noqa: E731
        elif fam.landscape == "ellipsoid":
            q = _rotation(rng, n)
            condition = 10 ** rng.uniform(3.0, 4.0)
            weights = _log_spaced(condition, n)
            params = {"rotation": q, "condition": condition, "weights": weights}
            raw = _weighted_powers(x_opt, q, weights, 2)
        elif fam.landscape == "rosenbrock":
            q = _rotation(rng, n)
            params = {"rotation": q}

            def raw(X: np.ndarray) -> np.ndarray:
                z = (X - x_opt) @ q.T + 1.0
                return (100.0 * (z[:, 1:] - z[:, :-1] ** 2) ** 2 + (1.0 - z[:, :-1]) ** 2).sum(axis=1)
        elif fam.landscape == "rugged":
            amplitude = 1.0
            params = {"amplitude": amplitude, "period": 1.0}

            def raw(X: np.ndarray) -> np.ndarray:
                z = X - x_opt
                return (z**2 + amplitude * (1.0 - np.cos(2 * np.pi * z))).sum(axis=1)
        elif fam.landscape == "quartic":
            q = _rotation(rng, n)
            weights = _log_spaced(10.0, n)
            params = {"rotation": q, "weights": weights}
            raw = _weighted_powers(x_opt, q, weights, 4)
        elif fam.landscape == "cone":
            q = _rotation(rng, n)
            weights = _log_spaced(100.0, n)  # under the root
            params = {"rotation": q, "weights": weights}
            squares = _weighted_powers(x_opt, q, weights, 2)
            raw = lambda X: np.sqrt(squares(X))  # noqa: E731
        elif fam.landscape == "ackley":

            def raw(X: np.ndarray) -> np.ndarray:
                z = X - x_opt
                return (-20.0 * np.exp(-0.2 * np.sqrt((z * z).mean(axis=1))) - np.exp(np.cos(2 * np.pi * z).mean(axis=1))
                        + 20.0 + math.e)
        elif fam.landscape == "styblinski":

            def raw(X: np.ndarray) -> np.ndarray:
                t = X - x_opt + STYBLINSKI_MIN
                return 0.5 * (t**4 - 16.0 * t**2 + 5.0 * t - _STYBLINSKI_LOW).sum(axis=1)
        elif fam.landscape == "diffpowers":
            q = _rotation(rng, n)
            powers = 2.0 + 4.0 * np.arange(n) / max(n - 1, 1)  # 2 along the first axis to 6 along the last
            params = {"rotation": q, "powers": powers}
            raw = lambda X: (np.abs((X - x_opt) @ q.T) ** powers).sum(axis=1)  # noqa: E731
        elif fam.landscape == "sharpridge":
            q = _rotation(rng, n)
            params = {"rotation": q}

            def raw(X: np.ndarray) -> np.ndarray:
                z = (X - x_opt) @ q.T
                return z[:, 0] ** 2 + 10.0 * np.sqrt((z[:, 1:] ** 2).sum(axis=1))
        elif fam.landscape == "levy":

            def raw(X: np.ndarray) -> np.ndarray:
                w = 1.0 + (X - x_opt) / 4.0  # the minimum at w = 1; cells of width 4
                inner = ((w[:, :-1] - 1.0) ** 2 * (1.0 + 10.0 * np.sin(np.pi * w[:, :-1] + 1.0) ** 2)).sum(axis=1)
                last = (w[:, -1] - 1.0) ** 2 * (1.0 + np.sin(2.0 * np.pi * w[:, -1]) ** 2)
                return np.sin(np.pi * w[:, 0]) ** 2 - np.sin(np.pi) ** 2 + inner + last
        elif fam.landscape == "griewank":
            divisor = np.sqrt(np.arange(1, n + 1) / 4.0)  # cells of width 2 pi sqrt(i / 4) along axis i

            def raw(X: np.ndarray) -> np.ndarray:
                z = X - x_opt
                return (z * z).sum(axis=1) / 40.0 - np.prod(np.cos(z / divisor), axis=1) + 1.0
        else:  # pragma: no cover - LANDSCAPES and the branches agree
            raise KeyError(fam.landscape)
    cube = x_opt + rng.uniform(-1.0, 1.0, (_NORMALISATION_SAMPLE, n))
    scale = float(np.mean(raw(cube) - raw(x_opt[None, :])[0]))
    problem = Problem(
        family=family, landscape=fam.landscape, noise=fam.noise, kind=fam.kind, noise_tag=fam.noise_tag, dim=n,
        seed=int(seed), x_opt=np.asarray(x_opt, dtype=float), f_opt=1.0, lower=np.full(n, -BOX), upper=np.full(n, BOX),
        scale=scale, _raw=raw, params=params,
    )
    problem.f_opt = float(problem.f_true(problem.x_opt))  # exactly 1 up to round-off of g(x*) = 0
    return problem


class Objective:
    """The noisy objective of one problem for one method's noise stream, counting its evaluations.

    Evaluation ``i`` (0-based, in call order) uses the ``i``-th standard normal of
    the stream ``(problem, seed, stream)``, drawn in seeded blocks of 1,024, so a
    run is reproducible and two streams are independent.
    """

    def __init__(self, problem: Problem, stream: int, *, common: bool = True) -> None:
        self.problem = problem
        self.stream = int(stream)
        self.common = bool(common)
        self._seen: dict[bytes, int] = {}
        self.n_evaluations = 0
        self._block_index = -1
        self._block = np.empty(0)

    def _z(self, i: int) -> float:
        b = i // _BLOCK
        if b != self._block_index:
            p = self.problem
            rng = np.random.default_rng([_key(p.family), p.dim, p.seed, self.stream, b])
            self._block, self._block_index = rng.standard_normal(_BLOCK), b
        return float(self._block[i % _BLOCK])

    def _seeded_z(self, *parts: int) -> float:
        """One standard normal draw from a generator seeded by (problem, seed, ``parts``)."""
        p = self.problem
        return float(np.random.default_rng([_key(p.family), p.dim, p.seed, *parts]).standard_normal())

    def __call__(self, x: np.ndarray) -> float:
        i = self.n_evaluations
        self.n_evaluations = i + 1
        frozen = self.problem.noise_model.kind == "frozen"
        if frozen or self.common:
            xb = np.ascontiguousarray(np.asarray(x, dtype=float)).tobytes()
            if frozen:  # deterministic: the draw is a function of the point alone, the same in every stream
                return self.problem.noisy_from_z(x, self._seeded_z(zlib.crc32(xb)))
            # common random numbers: the draw depends on the point and on how many times it was
            # evaluated before, not on the call order, so two methods that evaluate the same points
            # see the same noise (the pipeline and the same GA run to B follow one trajectory until
            # the pipeline's first evaluation the GA did not ask for)
            k = self._seen.get(xb, 0)
            self._seen[xb] = k + 1
            return self.problem.noisy_from_z(x, self._seeded_z(self.stream, zlib.crc32(xb), k))
        if i // _BLOCK != self._block_index:
            self._z(i)
        return self.problem.noisy_from_z(x, float(self._block[i % _BLOCK]))
