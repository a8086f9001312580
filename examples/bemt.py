"""Hover blade-element momentum theory (BEMT) with Prandtl tip/root losses and polar tables.

What it solves: a rotor of ``B`` blades in hover (no climb, no forward speed) at angular
speed ``omega`` (rad/s), in air of density ``rho`` (kg/m^3) and kinematic viscosity ``nu``
(m^2/s). Units are SI throughout; angles are **radians** in the solver's arguments and
results, **degrees** only where a name says ``_deg`` (polar tables, data files).

The model (Leishman, *Principles of Helicopter Aerodynamics*, 2nd ed., ch. 3, "Blade
Element Momentum Theory", without its small-angle and linear-lift simplifications):

* Each blade element at radius ``r`` sees the tangential speed ``omega r`` and the axial
  induced velocity ``v``; the inflow angle is ``phi = atan(v / (omega r))`` and the angle of
  attack ``alpha = theta - phi`` (``theta`` the local blade pitch/twist angle).
* Blade element: ``dT = B 1/2 rho W^2 c (Cl cos phi - Cd sin phi) dr`` and
  ``dQ = B 1/2 rho W^2 c (Cl sin phi + Cd cos phi) r dr`` with ``W^2 = (omega r)^2 + v^2``.
* Axial momentum on the annulus: ``dT = 4 pi r rho F v|v| dr`` (the signed form keeps the
  residual continuous through zero loading). Eliminating ``W`` gives one equation per
  station in ``phi`` alone: ``g(phi) = sigma Cn(theta - phi, Re) - 4 F sin(phi)|sin(phi)| = 0``
  with local solidity ``sigma = B c / (2 pi r)``.
* ``F = F_tip F_root`` is Prandtl's loss factor (Leishman eq. 3.120 for the tip, the same
  function applied to the distance from the blade root for the root, as in the AeroDyn
  theory manual): ``F_tip = 2/pi acos(exp(-B/2 (R - r) / (r |sin phi|)))``,
  ``F_root = 2/pi acos(exp(-B/2 (r - r_root) / (r_root |sin phi|)))``.
* **No swirl**: the tangential induced velocity is neglected (Leishman ch. 3 does the same
  for hover; the swirl kinetic energy is of order ``C_T^2`` and below 1 % of the power at these
  loadings). This keeps ``W = omega r / cos phi`` and hence the Reynolds number
  ``Re = W c / nu`` explicit in ``phi``, so each station's equation is one-dimensional and
  bracketed; the usual swirl factor ``a'/(1-a') = sigma Ct / (4 F sin phi cos phi)`` would
  also be singular as ``phi -> 0``. Compressibility is neglected (tip Mach about 0.2).

Root finding (vectorised over all stations at once, no per-station Python loop):

1. ``g`` at ``phi = 0+`` equals ``sigma Cn(theta)``; its sign gives the scan direction
   (positive: thrusting station, ``phi`` scanned up from 0 towards +90 deg; negative: the
   station pushes air upwards, scanned down towards -90 deg). ``g(+-90 deg)`` always has the
   opposite sign, so a root always exists.
2. **Multiple-solution rule**: ``g`` is evaluated on a scan grid of ``|phi|`` values and the
   **first sign change from ``phi = 0``** brackets the root, i.e. the solution with the
   smallest ``|phi|`` (smallest induced velocity). Why this one: ``g`` is, up to a positive
   factor, the excess of blade-element thrust over momentum thrust of the annulus, so a
   first-order dynamic-inflow model (``m dv/dt = dT_blade - dT_momentum``, the idea behind
   Pitt-Peters inflow) started from rest (``v = 0``, where ``g > 0``) increases ``v``
   monotonically and settles at the first zero of ``g``: the branch reached continuously
   from zero inflow. It is also a stable root (``g`` crosses from + to -), and it is the
   conservative one in stall (the highest angle of attack, lower lift than the attached-flow
   root at larger ``phi``). Stations where the scan saw more than one sign change are
   counted in ``HoverSolution.n_multiple``. Roots closer together than one scan step are not
   resolved (step 0.2 to 2.3 deg, finer at small ``|phi|``).
3. The bracket is refined with the Illinois variant of regula falsi (with a bisection step
   whenever the bracket does not shrink fast enough), to ``|g| < ftol`` or bracket width
   ``< xtol``.

Stall and non-convergence rule: a station whose angle of attack lies beyond the section's
stall angle (see :class:`PolarTable`) is *kept*, with the post-stall (Viterna) coefficients,
and flagged in ``HoverSolution.stalled``. A station whose bracket was not refined to the
tolerances within ``max_iter`` keeps the midpoint of its last bracket and is flagged in
``not_converged``; a station without a sign change (impossible with continuous polars, but
checked) contributes no load and is flagged in ``no_root``. No NaN is returned silently:
:attr:`HoverSolution.failure` gives the reason when the solution should not be used.

Polars: :class:`PolarTable` holds Cl and Cd on a uniform 0.1-degree grid of angle of attack
over [-180, 180] deg and a grid of Reynolds numbers, and interpolates bilinearly in
(alpha, ln Re), with Re clamped to the table's range (clamped stations are counted). Outside
the tabulated angles the data are extended with Viterna & Corrigan's post-stall model from
the last tabulated angle up to +-90 deg and a flat plate beyond.
"""

from __future__ import annotations

import logging
import math
import re as _re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

LOGGER = logging.getLogger("tao_opt.examples.bemt")

#: Uniform angle-of-attack grid of the tables, degrees.
ALPHA_STEP_DEG = 0.1
ALPHA_GRID_DEG = np.round(np.arange(-1800, 1801) * ALPHA_STEP_DEG, 10)
#: Viterna's maximum drag coefficient, 1.11 + 0.018 AR for a blade aspect ratio AR of about 10.
VITERNA_CD_MAX = 1.3

#: Sea-level standard air (ISA): density kg/m^3, kinematic viscosity m^2/s.
RHO_SEA_LEVEL = 1.225
NU_SEA_LEVEL = 1.4607e-5

DATA_DIR = Path(__file__).resolve().parent / "data"


# --------------------------------------------------------------------------- polars
def _viterna(alpha: NDArray, alpha_s: float, cl_s: float, cd_s: float,
             cd_max: float) -> tuple[NDArray, NDArray]:
    """Viterna & Corrigan (1982) post-stall Cl, Cd for ``alpha_s <= alpha <= pi/2`` (radians).

    Matches the tabulated ``cl_s, cd_s`` at ``alpha_s`` (continuity) and reaches the flat
    plate values ``Cl = 0, Cd = cd_max`` at 90 deg.
    """
    s, c = math.sin(alpha_s), math.cos(alpha_s)
    a2 = (cl_s - cd_max * s * c) * s / c**2
    b2 = (cd_s - cd_max * s**2) / c
    sa, ca = np.sin(alpha), np.cos(alpha)
    cl = 0.5 * cd_max * np.sin(2 * alpha) + a2 * ca**2 / sa
    cd = cd_max * sa**2 + b2 * ca
    return cl, cd


def _extend_polar(alpha_deg: NDArray, cl: NDArray, cd: NDArray,
                  cd_max: float) -> tuple[NDArray, NDArray]:
    """Resample one Reynolds number's polar on ``ALPHA_GRID_DEG`` and extend it to +-180 deg.

    Inside the tabulated range: linear interpolation (bridges XFOIL's missing angles).
    Above the largest tabulated angle: Viterna up to 90 deg; below the smallest: the same
    model mirrored (``Cl(-a) = -Cl'(a)``). Beyond +-90 deg: flat plate
    ``Cl = cd_max/2 sin 2a``, ``Cd = max(cd_max sin^2 a, min tabulated Cd)``, continuous at 90.
    """
    grid = ALPHA_GRID_DEG
    a = np.radians(grid)
    out_cl = np.interp(grid, alpha_deg, cl)
    out_cd = np.interp(grid, alpha_deg, cd)
    hi, lo = grid > alpha_deg[-1], grid < alpha_deg[0]
    up = hi & (grid <= 90.0)
    out_cl[up], out_cd[up] = _viterna(a[up], math.radians(alpha_deg[-1]), cl[-1], cd[-1], cd_max)
    down = lo & (grid >= -90.0)
    vcl, vcd = _viterna(-a[down], math.radians(-alpha_deg[0]), -cl[0], cd[0], cd_max)
    out_cl[down], out_cd[down] = -vcl, vcd
    flat = np.abs(grid) > 90.0
    out_cl[flat] = 0.5 * cd_max * np.sin(2 * a[flat])
    out_cd[flat] = np.maximum(cd_max * np.sin(a[flat]) ** 2, cd.min())
    return out_cl, out_cd


def _stall_angles(alpha_deg: NDArray, cl: NDArray) -> tuple[float, float]:
    """Stall angles (degrees): the first local extremum of Cl beyond +-2 deg on a 0.5-deg grid.

    Positive stall: scanning up from 2 deg, the first angle after which Cl decreases;
    negative stall: scanning down from -2 deg, the first after which Cl increases. Where Cl
    keeps rising (falling) to the end of the table, the table's end is returned. The 0.5-deg
    resampling ignores XFOIL's 0.1-deg wiggles.
    """
    grid = np.arange(math.ceil(alpha_deg[0] * 2) / 2, alpha_deg[-1] + 1e-9, 0.5)
    c = np.interp(grid, alpha_deg, cl)
    pos = np.nonzero((grid[:-1] >= 2.0) & (np.diff(c) < 0.0))[0]
    neg = np.nonzero((grid[1:] <= -2.0) & (np.diff(c) < 0.0))[0]
    a_pos = grid[pos[0]] if pos.size else alpha_deg[-1]
    a_neg = grid[neg[-1] + 1] if neg.size else alpha_deg[0]
    return float(a_neg), float(a_pos)


@dataclass(frozen=True, eq=False)
class PolarTable:
    """Cl and Cd of one section over angle of attack and Reynolds number.

    Attributes: ``name``; ``reynolds`` (n_re,) increasing; ``cl``, ``cd`` (n_re, n_alpha) on
    :data:`ALPHA_GRID_DEG`; per Reynolds number the tabulated range ``alpha_min_deg``,
    ``alpha_max_deg`` and the stall angles ``stall_neg_deg``, ``stall_pos_deg`` (degrees).
    Build with :meth:`from_samples`, :func:`read_xfoil_polars` or :func:`read_polar_csv`.
    """

    name: str
    reynolds: NDArray
    cl: NDArray
    cd: NDArray
    alpha_min_deg: NDArray
    alpha_max_deg: NDArray
    stall_neg_deg: NDArray
    stall_pos_deg: NDArray
    _log_re: NDArray = field(repr=False, default=None)  # type: ignore[assignment]
    _packed: NDArray = field(repr=False, default=None)  # type: ignore[assignment]
    _row_index: NDArray = field(repr=False, default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        object.__setattr__(self, "_log_re", np.log(self.reynolds))
        object.__setattr__(self, "_row_index", np.arange(self.reynolds.size, dtype=float))
        # Cl + i Cd: one gather fetches both (the interpolation weights are real).
        object.__setattr__(self, "_packed", (np.asarray(self.cl) + 1j * np.asarray(self.cd)).ravel())

    @classmethod
    def from_samples(cls, name: str, samples: Iterable[tuple[float, ArrayLike, ArrayLike, ArrayLike]],
                     *, cd_max: float = VITERNA_CD_MAX) -> "PolarTable":
        """Build a table from ``(reynolds, alpha_deg, cl, cd)`` samples, one per Reynolds number.

        Angles in degrees, any order (sorted here; duplicate angles keep the first row).
        Raises ValueError when a sample has fewer than 5 finite points, a non-positive
        Reynolds number, or two samples share a Reynolds number.
        """
        rows = []
        for re_, a, cl, cd in samples:
            a, cl, cd = (np.asarray(v, dtype=float).ravel() for v in (a, cl, cd))
            if not (a.shape == cl.shape == cd.shape):
                raise ValueError(f"samples of {name!r} at Re={re_}: alpha, cl, cd differ in length")
            ok = np.isfinite(a) & np.isfinite(cl) & np.isfinite(cd)
            a, cl, cd = a[ok], cl[ok], cd[ok]
            a, first = np.unique(a, return_index=True)
            if a.size < 5 or not re_ > 0:
                raise ValueError(f"samples of {name!r}: need Re > 0 and >= 5 finite points, "
                                 f"got Re={re_}, {a.size} points")
            rows.append((float(re_), a, cl[first], cd[first]))
        if not rows:
            raise ValueError(f"samples of {name!r}: empty")
        rows.sort(key=lambda row: row[0])
        res = np.array([row[0] for row in rows])
        if np.any(np.diff(res) <= 0):
            raise ValueError(f"samples of {name!r}: repeated Reynolds numbers {res.tolist()}")
        ext = [_extend_polar(a, cl, cd, cd_max) for _, a, cl, cd in rows]
        stall = np.array([_stall_angles(a, cl) for _, a, cl, _ in rows])
        if res.size == 1:  # a second, identical row keeps the interpolation code uniform
            res, ext, stall = np.array([res[0], res[0] * 10.0]), ext * 2, np.vstack([stall] * 2)
            rows = rows * 2
        return cls(name=name, reynolds=res,
                   cl=np.array([e[0] for e in ext]), cd=np.array([e[1] for e in ext]),
                   alpha_min_deg=np.array([row[1][0] for row in rows]),
                   alpha_max_deg=np.array([row[1][-1] for row in rows]),
                   stall_neg_deg=stall[:, 0], stall_pos_deg=stall[:, 1])

    def _re_weights(self, reynolds: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        """Lower Re index, weight of the upper row (linear in ln Re), and the clamped mask."""
        lr = np.log(np.maximum(reynolds, 1e-300))
        j, s = self._re_index(lr)
        return j, s, (lr < self._log_re[0]) | (lr > self._log_re[-1])

    def _re_index(self, log_re: NDArray) -> tuple[NDArray, NDArray]:
        # fractional row index, clamped to the table's ends by np.interp itself
        pos = np.interp(log_re, self._log_re, self._row_index)
        j = np.minimum(pos.astype(np.intp), self._log_re.size - 2)
        return j, pos - j

    def prepare_reynolds(self, reynolds: ArrayLike,
                         group: NDArray | None = None) -> tuple[NDArray, NDArray]:
        """The Reynolds-number part of a look-up: flat row offsets and the ln Re weight.

        Split from :meth:`lookup` so that a solver can prepare it once for a fixed grid of
        Reynolds numbers. ``group`` (internal, used by :class:`StationPolars`) selects a
        pre-blended table per last-axis entry.
        """
        j, s = self._re_index(np.log(np.maximum(np.asarray(reynolds, dtype=float), 1e-300)))
        offset = j * ALPHA_GRID_DEG.size
        if group is not None:
            offset = offset + group * (self.reynolds.size * ALPHA_GRID_DEG.size)
        return offset, s

    def lookup(self, alpha: ArrayLike, prepared: tuple[NDArray, NDArray]) -> tuple[NDArray, NDArray]:
        """Cl, Cd at ``alpha`` (radians, any value: wrapped to [-pi, pi)) and the Reynolds
        numbers of ``prepared`` (from :meth:`prepare_reynolds`; broadcast with ``alpha``)."""
        offset, s = prepared
        # grid position of alpha wrapped to [-180, 180) deg (the grid starts at -180 deg)
        pos = (np.asarray(alpha, dtype=float) * (180.0 / np.pi) + 180.0) % 360.0
        pos *= 1.0 / ALPHA_STEP_DEG
        i = np.minimum(pos.astype(np.intp), ALPHA_GRID_DEG.size - 2)
        t = pos - i
        k = offset + i
        n_a = ALPHA_GRID_DEG.size
        table = self._packed
        lo = table[k]
        lo = lo + t * (table[k + 1] - lo)
        hi = table[k + n_a]
        hi = hi + t * (table[k + n_a + 1] - hi)
        out = lo + s * (hi - lo)
        return out.real, out.imag

    def coefficients(self, alpha: ArrayLike, reynolds: ArrayLike,
                     group: NDArray | None = None) -> tuple[NDArray, NDArray]:
        """Cl and Cd at angle of attack ``alpha`` (radians, any value: wrapped to [-pi, pi))
        and Reynolds number ``reynolds`` (broadcast together; clamped to the table's range).

        Bilinear interpolation in (alpha, ln Re). Pure and vectorised.
        """
        return self.lookup(alpha, self.prepare_reynolds(reynolds, group))

    def stall_limits(self, reynolds: ArrayLike,
                     group: NDArray | None = None) -> tuple[NDArray, NDArray]:
        """Negative and positive stall angles (radians) at ``reynolds`` (interpolated in ln Re)."""
        j, s, _ = self._re_weights(np.asarray(reynolds, dtype=float))
        if group is not None:
            j = j + group * self.reynolds.size
        out = []
        for table in (self.stall_neg_deg, self.stall_pos_deg):
            flat = np.ravel(table)
            out.append(np.radians(flat[j] + s * (flat[j + 1] - flat[j])))
        return out[0], out[1]

    def reynolds_clamped(self, reynolds: ArrayLike) -> NDArray:
        """Boolean mask: where ``reynolds`` lies outside the table's Reynolds range."""
        return self._re_weights(np.asarray(reynolds, dtype=float))[2]

    def stall_and_clamp(self, reynolds: ArrayLike, group: NDArray | None = None
                        ) -> tuple[NDArray, NDArray, NDArray]:
        """:meth:`stall_limits` and :meth:`reynolds_clamped` in one pass."""
        j, s, clamped = self._re_weights(np.asarray(reynolds, dtype=float))
        if group is not None:
            j = j + group * self.reynolds.size
        out = []
        for table in (self.stall_neg_deg, self.stall_pos_deg):
            flat = np.ravel(table)
            out.append(np.radians(flat[j] + s * (flat[j + 1] - flat[j])))
        return out[0], out[1], clamped


_RE_HEADER = _re.compile(r"Re\s*=\s*([0-9.]+)\s*e\s*([0-9]+)")


def read_xfoil_polar(path: str | Path) -> tuple[float, NDArray, NDArray, NDArray]:
    """Read one XFOIL polar file: returns ``(reynolds, alpha_deg, cl, cd)``, sorted by alpha.

    Accepts CRLF or LF line endings, rows in any order, ``-0.000``, missing angles. The
    Reynolds number is read from the header (``Re = 0.010 e 6``). Raises ValueError when the
    header has no Reynolds number or the file has no data rows.
    """
    text = Path(path).read_text(encoding="ascii", errors="replace")
    lines = text.splitlines()  # handles \r\n and \n alike
    match = next((m for m in map(_RE_HEADER.search, lines) if m), None)
    if match is None:
        raise ValueError(f"path {path}: no 'Re = x e 6' in the XFOIL header")
    reynolds = float(match.group(1)) * 10.0 ** int(match.group(2))
    start = next((i + 1 for i, line in enumerate(lines) if line.strip().startswith("------")), None)
    rows = [line.split() for line in lines[start or len(lines):] if line.strip()]
    if not rows:
        raise ValueError(f"path {path}: no polar rows after the '------' line")
    data = np.array([[float(v) for v in row[:3]] for row in rows])
    order = np.argsort(data[:, 0], kind="stable")
    data = data[order]
    return reynolds, data[:, 0], data[:, 1], data[:, 2]


def read_xfoil_polars(paths: Iterable[str | Path], name: str) -> PolarTable:
    """A :class:`PolarTable` from several XFOIL polar files (one per Reynolds number)."""
    return PolarTable.from_samples(name, [read_xfoil_polar(p) for p in paths])


def read_polar_csv(path: str | Path, name: str | None = None) -> PolarTable:
    """A :class:`PolarTable` from a CSV with columns ``reynolds, alpha_deg, cl, cd[, ...]``.

    Lines starting with ``#`` are comments; the first other line is the header. This is the
    format ``make_polars.py`` writes. Raises ValueError when a column is missing.
    """
    path = Path(path)
    lines = [ln for ln in path.read_text(encoding="utf-8").splitlines()
             if ln.strip() and not ln.startswith("#")]
    header = [h.strip() for h in lines[0].split(",")]
    missing = {"reynolds", "alpha_deg", "cl", "cd"} - set(header)
    if missing:
        raise ValueError(f"path {path}: missing columns {sorted(missing)}")
    data = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    col = {h: data[:, k] for k, h in enumerate(header)}
    samples = [(re_, col["alpha_deg"][col["reynolds"] == re_], col["cl"][col["reynolds"] == re_],
                col["cd"][col["reynolds"] == re_]) for re_ in np.unique(col["reynolds"])]
    return PolarTable.from_samples(name or path.stem, samples)


@dataclass(frozen=True, eq=False)
class StationPolars:
    """The sections along a blade: each station's Cl, Cd is a weighted sum of the tables'.

    ``tables`` is a tuple of :class:`PolarTable`; ``weights`` has shape (n_tables, n_stations),
    non-negative, each column summing to 1 (linear blending of the coefficients, e.g. between
    a root and a tip airfoil). Raises ValueError otherwise.

    Speed: when all tables share one Reynolds grid (as the rotor's NeuralFoil tables do), the
    tables are pre-blended once per distinct weight column. Blending the grid values and then
    interpolating bilinearly equals interpolating and then blending (both are linear), so the
    result is the same as blending the coefficients, with one table look-up per station.
    """

    tables: tuple[PolarTable, ...]
    weights: NDArray
    _merged: PolarTable | None = field(repr=False, default=None)
    _group: NDArray | None = field(repr=False, default=None)

    def __post_init__(self) -> None:
        w = np.asarray(self.weights, dtype=float)
        if w.ndim == 1:
            w = w[None, :]
        if w.shape[0] != len(self.tables) or np.any(w < 0) or not np.allclose(w.sum(axis=0), 1.0):
            raise ValueError(f"weights must have shape ({len(self.tables)}, n_stations), be >= 0 "
                             f"and sum to 1 per station; got shape {w.shape}")
        object.__setattr__(self, "weights", w)
        first = self.tables[0].reynolds
        if all(t.reynolds.shape == first.shape and np.array_equal(t.reynolds, first)
               for t in self.tables):
            self._premix(w)

    def _premix(self, w: NDArray) -> None:
        columns, group = np.unique(np.round(w.T, 12), axis=0, return_inverse=True)
        def mix(attr: str) -> NDArray:
            return np.stack([sum(c * getattr(t, attr) for c, t in zip(col, self.tables))
                             for col in columns])
        t0 = self.tables[0]
        merged = PolarTable(name="+".join(t.name for t in self.tables), reynolds=t0.reynolds,
                            cl=mix("cl"), cd=mix("cd"), alpha_min_deg=mix("alpha_min_deg"),
                            alpha_max_deg=mix("alpha_max_deg"), stall_neg_deg=mix("stall_neg_deg"),
                            stall_pos_deg=mix("stall_pos_deg"))
        object.__setattr__(self, "_merged", merged)
        object.__setattr__(self, "_group", np.asarray(group, dtype=np.intp).ravel())

    @classmethod
    def single(cls, table: PolarTable, n_stations: int) -> "StationPolars":
        """One section all along the blade."""
        return cls((table,), np.ones((1, n_stations)))

    @property
    def n_stations(self) -> int:
        """Number of blade stations."""
        return self.weights.shape[1]

    def _blend(self, values: Sequence[tuple[NDArray, NDArray]]) -> tuple[NDArray, NDArray]:
        first = [self.weights[0] * v for v in values[0]]
        for w, vals in zip(self.weights[1:], values[1:]):
            first = [f + w * v for f, v in zip(first, vals)]
        return first[0], first[1]

    def prepare(self, reynolds: NDArray) -> object:
        """The Reynolds-number part of :meth:`lookup`, for a fixed set of Reynolds numbers."""
        if self._merged is not None:
            return self._merged.prepare_reynolds(reynolds, group=self._group)
        return reynolds

    def lookup(self, alpha: NDArray, prepared: object) -> tuple[NDArray, NDArray]:
        """Cl, Cd at ``alpha`` (radians) and the Reynolds numbers given to :meth:`prepare`."""
        if self._merged is not None:
            return self._merged.lookup(alpha, prepared)  # type: ignore[arg-type]
        return self._blend([t.coefficients(alpha, prepared) for t in self.tables])

    def coefficients(self, alpha: NDArray, reynolds: NDArray) -> tuple[NDArray, NDArray]:
        """Cl, Cd; ``alpha`` (radians) and ``reynolds`` have the stations on the last axis."""
        return self.lookup(alpha, self.prepare(reynolds))

    def stall_limits(self, reynolds: NDArray) -> tuple[NDArray, NDArray]:
        """Blended negative and positive stall angles (radians) per station."""
        if self._merged is not None:
            return self._merged.stall_limits(reynolds, group=self._group)
        return self._blend([t.stall_limits(reynolds) for t in self.tables])

    def reynolds_clamped(self, reynolds: NDArray) -> NDArray:
        """Where a table with non-zero weight is used outside its Reynolds range."""
        out = np.zeros(np.shape(reynolds), dtype=bool)
        for w, t in zip(self.weights, self.tables):
            out |= (w > 0) & t.reynolds_clamped(reynolds)
        return out

    def stall_and_clamp(self, reynolds: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        """:meth:`stall_limits` and :meth:`reynolds_clamped` in one pass (radians, mask)."""
        if self._merged is not None:
            return self._merged.stall_and_clamp(reynolds, group=self._group)
        neg, pos = self.stall_limits(reynolds)
        return neg, pos, self.reynolds_clamped(reynolds)


# --------------------------------------------------------------------------- blade
def element_stations(root_radius: float, radius: float, n_elements: int,
                     spacing: str = "cosine") -> tuple[NDArray, NDArray]:
    """Mid-points and widths (m) of ``n_elements`` blade elements between root and tip.

    ``spacing="cosine"`` clusters the elements at both ends, where the root and tip losses
    change quickly; ``"uniform"`` gives equal widths. Raises ValueError for
    ``0 <= root_radius < radius`` violated, ``n_elements < 2`` or an unknown spacing.
    """
    if not (0.0 <= root_radius < radius):
        raise ValueError(f"need 0 <= root_radius < radius, got root_radius={root_radius}, "
                         f"radius={radius}")
    if n_elements < 2:
        raise ValueError(f"n_elements must be >= 2, got {n_elements}")
    u = np.linspace(0.0, 1.0, n_elements + 1)
    if spacing == "cosine":
        u = 0.5 * (1.0 - np.cos(np.pi * u))
    elif spacing != "uniform":
        raise ValueError(f"spacing must be 'cosine' or 'uniform', got {spacing!r}")
    edges = root_radius + (radius - root_radius) * u
    return 0.5 * (edges[1:] + edges[:-1]), np.diff(edges)


@dataclass(frozen=True, eq=False)
class Blade:
    """Blade geometry of a rotor, discretised into elements.

    ``n_blades``; ``radius`` R (m, tip); ``root_radius`` (m, inner end of the lifting blade,
    where the root loss acts); ``r``, ``dr`` element mid-points and widths (m); ``chord`` (m);
    ``twist`` blade pitch angle per element (radians, from the plane of rotation);
    ``polars`` the sections (:class:`StationPolars`). Raises ValueError on inconsistent or
    non-physical values (names the field).
    """

    n_blades: int
    radius: float
    root_radius: float
    r: NDArray
    dr: NDArray
    chord: NDArray
    twist: NDArray
    polars: StationPolars

    def __post_init__(self) -> None:
        if int(self.n_blades) != self.n_blades or self.n_blades < 1:
            raise ValueError(f"n_blades must be a positive integer, got {self.n_blades!r}")
        if not (0.0 < self.radius and 0.0 <= self.root_radius < self.radius):
            raise ValueError(f"need 0 <= root_radius < radius, got {self.root_radius}, {self.radius}")
        for name in ("r", "dr", "chord", "twist"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.ndim != 1 or arr.size != np.asarray(self.r).size or not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} must be a finite 1-D array of one value per station")
            object.__setattr__(self, name, arr)
        if np.any(self.r <= self.root_radius) or np.any(self.r >= self.radius):
            raise ValueError("r must lie strictly between root_radius and radius")
        if np.any(self.dr <= 0) or np.any(self.chord <= 0):
            raise ValueError("dr and chord must be positive")
        if self.polars.n_stations != self.r.size:
            raise ValueError(f"polars has {self.polars.n_stations} stations, r has {self.r.size}")

    def with_twist(self, twist: ArrayLike) -> "Blade":
        """The same blade with another twist (radians, one value per station)."""
        return Blade(self.n_blades, self.radius, self.root_radius, self.r, self.dr,
                     self.chord, np.asarray(twist, dtype=float), self.polars)

    @property
    def disk_area(self) -> float:
        """Rotor disk area pi R^2 (m^2)."""
        return math.pi * self.radius**2


# --------------------------------------------------------------------------- solution
@dataclass(frozen=True, eq=False)
class HoverSolution:
    """Result of :func:`solve_hover`. SI units; angles in radians.

    Integrated: ``thrust`` (N), ``torque`` (N m), ``power`` (W), ``omega`` (rad/s), ``rho``
    (kg/m^3), ``radius`` (m). Per station: ``phi`` inflow angle, ``alpha`` angle of attack,
    ``reynolds``, ``cl``, ``cd``, ``loss`` (Prandtl F), ``d_thrust`` (N), ``d_torque`` (N m),
    and the flags ``stalled``, ``not_converged``, ``no_root``, ``multiple`` (more than one
    root seen by the scan; the smallest |phi| was taken), ``re_clamped``.
    """

    thrust: float
    torque: float
    power: float
    omega: float
    rho: float
    radius: float
    phi: NDArray
    alpha: NDArray
    reynolds: NDArray
    cl: NDArray
    cd: NDArray
    loss: NDArray
    d_thrust: NDArray
    d_torque: NDArray
    stalled: NDArray
    not_converged: NDArray
    no_root: NDArray
    multiple: NDArray
    re_clamped: NDArray
    iterations: int

    @property
    def n_stalled(self) -> int:
        """Stations beyond their stall angle (kept, post-stall coefficients)."""
        return int(self.stalled.sum())

    @property
    def n_failed(self) -> int:
        """Stations not converged or without a root."""
        return int((self.not_converged | self.no_root).sum())

    @property
    def n_multiple(self) -> int:
        """Stations where the scan saw several inflow-angle solutions."""
        return int(self.multiple.sum())

    @property
    def figure_of_merit(self) -> float:
        """Hover figure of merit ``T^1.5 / sqrt(2 rho A) / P``; NaN when T <= 0 or P <= 0
        (check :attr:`failure` first)."""
        if not (self.thrust > 0 and self.power > 0):
            return math.nan
        area = math.pi * self.radius**2
        return self.thrust**1.5 / math.sqrt(2.0 * self.rho * area) / self.power

    @property
    def ct_uiuc(self) -> float:
        """Thrust coefficient ``T / (rho n^2 D^4)``, n in rev/s (UIUC propeller normalisation)."""
        n = self.omega / (2 * math.pi)
        return self.thrust / (self.rho * n**2 * (2 * self.radius) ** 4)

    @property
    def cp_uiuc(self) -> float:
        """Power coefficient ``P / (rho n^3 D^5)``, n in rev/s (UIUC propeller normalisation)."""
        n = self.omega / (2 * math.pi)
        return self.power / (self.rho * n**3 * (2 * self.radius) ** 5)

    @property
    def ct(self) -> float:
        """Rotorcraft thrust coefficient ``T / (rho A (omega R)^2)``."""
        return self.thrust / (self.rho * math.pi * self.radius**2 * (self.omega * self.radius) ** 2)

    def failure(self, max_failed: int = 0) -> str | None:
        """Why the solution should not be used, or None: non-finite loads, more than
        ``max_failed`` failed stations, non-positive thrust or power."""
        if not (math.isfinite(self.thrust) and math.isfinite(self.power)):
            return "non-finite thrust or power"
        if self.n_failed > max_failed:
            return f"{self.n_failed} stations failed (not converged or no root)"
        if self.thrust <= 0:
            return f"non-positive thrust {self.thrust:.4g} N"
        if self.power <= 0:
            return f"non-positive power {self.power:.4g} W"
        return None


# --------------------------------------------------------------------------- solver
#: |phi| scan grid, radians: dense near 0 (hover inflow angles are a few degrees), to 90 deg.
N_SCAN = 72
_SCAN_U = np.linspace(0.0, 1.0, N_SCAN + 1)[1:]
PHI_SCAN = 0.5 * np.pi * (0.15 * _SCAN_U + 0.85 * _SCAN_U**2)
_PHI_ZERO = 1e-9


def _check_conditions(omega: float, rho: float, nu: float, xtol: float, ftol: float,
                      max_iter: int) -> None:
    if int(max_iter) != max_iter or max_iter < 1:
        raise ValueError(f"max_iter must be a positive integer, got {max_iter!r}")
    for name, value in (("omega", omega), ("rho", rho), ("nu", nu), ("xtol", xtol),
                        ("ftol", ftol)):
        if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite positive number, got {value!r}")


class HoverSolver:
    """Hover BEMT of one blade geometry at one operating condition, for any twist.

    Everything that does not depend on the twist is computed once here: solidity, Prandtl
    loss factors and Reynolds numbers on the ``|phi|`` scan grid (at fixed ``phi`` they
    depend on geometry and ``omega`` only, since without swirl ``Re = omega r c / (nu cos
    phi)``) and their polar-table row offsets. An optimiser calling :meth:`solve` for many
    twists of the same rotor pays only for the twist-dependent part.

    Arguments as :func:`solve_hover`. Raises ValueError for non-positive or non-finite
    ``omega``, ``rho``, ``nu``, ``xtol``, ``ftol``, or ``max_iter < 1``.
    """

    def __init__(self, blade: Blade, omega: float, *, rho: float = RHO_SEA_LEVEL,
                 nu: float = NU_SEA_LEVEL, tip_loss: bool = True, root_loss: bool = True,
                 xtol: float = 1e-8, ftol: float = 1e-10, max_iter: int = 60) -> None:
        _check_conditions(omega, rho, nu, xtol, ftol, max_iter)
        self.blade, self.omega, self.rho, self.nu = blade, float(omega), float(rho), float(nu)
        self.xtol, self.ftol, self.max_iter = float(xtol), float(ftol), int(max_iter)
        half_b = 0.5 * blade.n_blades
        self._sigma = blade.n_blades * blade.chord / (2 * math.pi * blade.r)
        self._tip: NDArray | None = (half_b * (blade.radius - blade.r) / blade.r
                                     if tip_loss else None)
        has_root = root_loss and blade.root_radius > 0
        self._root: NDArray | None = (half_b * (blade.r - blade.root_radius) / blade.root_radius
                                      if has_root else None)
        self._re_factor = self.omega * blade.r * blade.chord / self.nu
        sin_u, cos_u = np.sin(PHI_SCAN)[:, None], np.cos(PHI_SCAN)[:, None]
        self._scan_sin, self._scan_cos = sin_u, cos_u
        self._scan_4f_sin2 = 4.0 * self.loss(PHI_SCAN[:, None]) * sin_u**2
        self._scan_re = blade.polars.prepare(self._re_factor / cos_u)
        self._zero_re = blade.polars.prepare(self._re_factor)

    def loss(self, phi: NDArray) -> NDArray:
        """Prandtl tip x root loss factor F at inflow angle ``phi`` (radians, per station)."""
        inv = 1.0 / np.maximum(np.abs(np.sin(phi)), 1e-12)
        if self._tip is not None and self._root is not None:
            return (4.0 / np.pi**2) * (np.arccos(np.exp(-self._tip * inv))
                                       * np.arccos(np.exp(-self._root * inv)))
        if self._tip is not None:
            return (2.0 / np.pi) * np.arccos(np.exp(-self._tip * inv))
        if self._root is not None:
            return (2.0 / np.pi) * np.arccos(np.exp(-self._root * inv))
        return np.ones(np.shape(phi))

    def _state(self, twist: NDArray, phi: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """Angle of attack, Reynolds number, Cl, Cd at ``phi``."""
        alpha = twist - phi
        reynolds = self._re_factor / np.cos(phi)
        cl, cd = self.blade.polars.coefficients(alpha, reynolds)
        return alpha, reynolds, cl, cd

    def residual(self, twist: NDArray, phi: NDArray) -> NDArray:
        """``g(phi) = sigma (Cl cos phi - Cd sin phi) - 4 F sin(phi)|sin(phi)|`` per station."""
        return self._residual_state(twist, phi)[0]

    def _residual_state(self, twist: NDArray, phi: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        """``g(phi)`` and the Cl, Cd it used (kept by the root finder for the loads)."""
        _, _, cl, cd = self._state(twist, phi)
        sin, cos = np.sin(phi), np.cos(phi)
        g = self._sigma * (cl * cos - cd * sin) - 4.0 * self.loss(phi) * sin * np.abs(sin)
        return g, cl, cd

    def _bracket(self, twist: NDArray) -> tuple[NDArray, ...]:
        """Scan direction and first sign change of every station (module docstring, 1-2).

        Returns ``direction`` (+1/-1), bracket ends ``lo, hi`` in ``|phi|`` and their values
        of ``h = direction g(direction |phi|)`` (``h_lo > 0 >= h_hi``), ``found``, ``multiple``.
        """
        polars = self.blade.polars
        # phi -> 0+: F -> 1, sin -> 0, so g = sigma Cl(theta) at Re = omega r c / nu
        g0 = self._sigma * polars.lookup(twist, self._zero_re)[0]
        direction = np.where(g0 >= 0.0, 1.0, -1.0)
        cl, cd = polars.lookup(twist - direction * PHI_SCAN[:, None], self._scan_re)
        # h = direction g(direction u), with sin(-u) = -sin(u) and F, cos, Re even in u
        h = (direction * self._sigma * (cl * self._scan_cos - direction * cd * self._scan_sin)
             - self._scan_4f_sin2)
        h = np.vstack([np.abs(g0)[None, :], h])
        u = np.concatenate([[0.0], PHI_SCAN])
        change = (h[:-1] > 0.0) & (h[1:] <= 0.0)
        found = change.any(axis=0)
        k = np.argmax(change, axis=0)                            # first sign change from phi = 0
        cols = np.arange(h.shape[1])
        multiple = np.count_nonzero(np.diff(h > 0.0, axis=0), axis=0) > 1
        return direction, u[k], u[k + 1], h[k, cols], h[k + 1, cols], found, multiple

    def solve(self, twist: ArrayLike | None = None) -> HoverSolution:
        """Solve for ``twist`` (radians, one per station; default: the blade's own twist).

        Raises ValueError when ``twist`` has the wrong shape or a non-finite value."""
        twist = self.blade.twist if twist is None else np.asarray(twist, dtype=float)
        if twist.shape != self.blade.r.shape or not np.all(np.isfinite(twist)):
            raise ValueError(f"twist must be {self.blade.r.size} finite angles in radians, "
                             f"got shape {twist.shape}")
        direction, lo, hi, h_lo, h_hi, found, multiple = self._bracket(twist)
        h_lo, h_hi = np.where(found, h_lo, 1.0), np.where(found, h_hi, -1.0)
        def h(u: NDArray) -> tuple[NDArray, NDArray, NDArray]:
            g, cl, cd = self._residual_state(twist, direction * u)
            return direction * g, cl, cd

        root, done, iterations, kept = _illinois(h, lo, hi, h_lo, h_hi, self.xtol, self.ftol,
                                                 self.max_iter)
        return self._solution(twist, direction * root, found, found & ~done, multiple,
                              iterations, kept)

    def _solution(self, twist: NDArray, phi: NDArray, found: NDArray, not_converged: NDArray,
                  multiple: NDArray, iterations: int,
                  kept: tuple[NDArray, NDArray] | None = None) -> HoverSolution:
        """Loads at the solved inflow angles (rule for failed stations: module docstring).

        ``kept``: Cl, Cd at ``phi`` from the root finder (NaN where it has none)."""
        blade, omega, rho = self.blade, self.omega, self.rho
        alpha = twist - phi
        reynolds = self._re_factor / np.cos(phi)
        if kept is None or np.isnan(kept[0]).any():
            cl, cd = blade.polars.coefficients(alpha, reynolds)
        else:
            cl, cd = kept
        sin, cos = np.sin(phi), np.cos(phi)
        q = 0.5 * rho * (omega * blade.r / cos) ** 2 * blade.chord * blade.n_blades * blade.dr
        d_thrust = np.where(found, q * (cl * cos - cd * sin), 0.0)
        d_torque = np.where(found, q * (cl * sin + cd * cos) * blade.r, 0.0)
        stall_neg, stall_pos, clamped = blade.polars.stall_and_clamp(reynolds)
        if (~found).any() or not_converged.any():
            LOGGER.debug("hover BEMT: %d stations without root, %d not converged",
                         int((~found).sum()), int(not_converged.sum()))
        torque = float(d_torque.sum())
        return HoverSolution(
            thrust=float(d_thrust.sum()), torque=torque, power=torque * omega, omega=omega,
            rho=rho, radius=blade.radius, phi=phi, alpha=alpha, reynolds=reynolds, cl=cl, cd=cd,
            loss=self.loss(phi), d_thrust=d_thrust, d_torque=d_torque,
            stalled=(alpha > stall_pos) | (alpha < stall_neg), not_converged=not_converged,
            no_root=~found, multiple=multiple, re_clamped=clamped, iterations=iterations)


def _illinois(func, lo: NDArray, hi: NDArray, f_lo: NDArray, f_hi: NDArray, xtol: float,
              ftol: float, max_iter: int) -> tuple[NDArray, NDArray, int, tuple[NDArray, ...]]:
    """Vectorised regula falsi (Illinois family, Anderson-Bjorck variant) on brackets with
    ``f_lo > 0 >= f_hi``; ``func(x)`` returns ``(f, *extras)`` (arrays like ``x``).

    Returns the roots, a converged mask, the number of iterations and the extras at the
    roots (NaN where the root was not an iterate: converged before the first iteration, or
    not converged, whose root is its bracket's midpoint). Every eighth iteration is a
    bisection where the bracket has not at least halved in the meantime (typical solves
    converge in 4 to 7 iterations, before it acts): a guard that bounds the cost on
    pathological, kinked residuals of tabulated polars.
    """
    root = np.where(f_hi == 0.0, hi, 0.5 * (lo + hi))
    done = (f_hi == 0.0) | (hi - lo < xtol)
    side = np.zeros(lo.shape, dtype=np.int8)
    width0 = hi - lo
    kept: tuple[NDArray, ...] = ()
    it = 0
    # Converged stations keep iterating with the others (cheaper than masking); their root
    # (and extras) are frozen at the iterate that met the tolerance.
    while it < max_iter and not done.all():
        it += 1
        with np.errstate(divide="ignore", invalid="ignore"):
            x = hi - f_hi * (hi - lo) / (f_hi - f_lo)
        bad = ~((x > lo) & (x < hi))
        if it % 8 == 0:
            bad |= (hi - lo) > 0.5 * width0
            width0 = hi - lo
        x = np.where(bad, 0.5 * (lo + hi), x)
        f, *extras = func(x)
        if not kept:
            kept = tuple(np.full(lo.shape, np.nan) for _ in extras)
        left = f > 0.0                                           # root in [x, hi]
        # Anderson-Bjorck: when the same end is replaced twice running, scale the other
        # end's value by m = 1 - f_new / f_old (0.5, i.e. Illinois, when m is not in (0, 1))
        with np.errstate(divide="ignore", invalid="ignore"):
            m = 1.0 - f / np.where(left, f_lo, f_hi)
        m = np.where((m > 0.0) & (m < 1.0), m, 0.5)          # also catches f_old == 0, NaN
        f_hi = np.where(left & (side == -1), m * f_hi, f_hi)
        f_lo = np.where(~left & (side == 1), m * f_lo, f_lo)
        lo, f_lo = np.where(left, x, lo), np.where(left, f, f_lo)
        hi, f_hi = np.where(left, hi, x), np.where(left, f_hi, f)
        side = np.where(left, -1, 1).astype(np.int8)
        new = ((np.abs(f) < ftol) | (hi - lo < xtol)) & ~done
        root = np.where(new, x, root)
        kept = tuple(np.where(new, e, k) for e, k in zip(extras, kept))
        done |= new
    unconverged = ~done
    if unconverged.any():
        root = np.where(unconverged, 0.5 * (lo + hi), root)
        kept = tuple(np.where(unconverged, np.nan, k) for k in kept)
    return root, done, it, kept


def solve_hover(blade: Blade, omega: float, *, rho: float = RHO_SEA_LEVEL,
                nu: float = NU_SEA_LEVEL, tip_loss: bool = True, root_loss: bool = True,
                xtol: float = 1e-8, ftol: float = 1e-10, max_iter: int = 60) -> HoverSolution:
    """Solve the hover BEMT equations of ``blade`` at angular speed ``omega`` (rad/s).

    ``rho`` air density (kg/m^3), ``nu`` kinematic viscosity (m^2/s); ``tip_loss`` and
    ``root_loss`` switch Prandtl's factors (on by default; off is for checks against
    closed-form momentum theory); ``xtol`` (radians) and ``ftol`` are the root finder's
    tolerances on bracket width and residual, ``max_iter`` its iteration limit. Rules for
    several roots, stall and non-convergence: module docstring. For many twists of one
    rotor use :class:`HoverSolver`. Raises ValueError for non-positive or non-finite
    ``omega``, ``rho``, ``nu``, ``xtol``, ``ftol``, or ``max_iter < 1``.
    """
    return HoverSolver(blade, omega, rho=rho, nu=nu, tip_loss=tip_loss, root_loss=root_loss,
                       xtol=xtol, ftol=ftol, max_iter=max_iter).solve()


def rpm_to_omega(rpm: float) -> float:
    """Rotational speed: rev/min -> rad/s."""
    return float(rpm) * 2.0 * math.pi / 60.0


# --------------------------------------------------------------------------- DA4002 validation
DA4002_DIR = DATA_DIR / "da4002"
DA4002_RADIUS = 0.1143          # m (9 in diameter)
DA4002_ROOT_CUTOUT = 0.1        # r/R, the source's root cutout
DA4002_NU = 1.46e-5             # m^2/s, the source's viscosity


@dataclass(frozen=True, eq=False)
class ValidationRow:
    """One speed of the DA4002 comparison: measured and computed UIUC CT, CP, errors (%),
    Reynolds number at 0.75 R and the station flags."""

    rpm: float
    ct_measured: float
    cp_measured: float
    ct: float
    cp: float
    re_75: float
    n_stalled: int
    n_multiple: int
    n_failed: int

    @property
    def ct_error_percent(self) -> float:
        """(computed - measured) / measured, percent."""
        return 100.0 * (self.ct - self.ct_measured) / self.ct_measured

    @property
    def cp_error_percent(self) -> float:
        """(computed - measured) / measured, percent."""
        return 100.0 * (self.cp - self.cp_measured) / self.cp_measured


def da4002_blade(folder: str | Path = DA4002_DIR, n_elements: int = 40) -> Blade:
    """The DA4002 9x6.75 propeller as a :class:`Blade` (see ``data/da4002/README.md``).

    The tabulated chord and twist (at r/R = 0.15 ... 1.00) are interpolated linearly onto
    element mid-points (cosine spacing) between the source's root cutout 0.1 R and the tip,
    held constant below 0.15 R; polars: the SDA1075 XFOIL files; no pitch offset.
    """
    folder = Path(folder)
    geom = np.loadtxt(folder / "geometry.csv", delimiter=",", skiprows=1)
    r, dr = element_stations(DA4002_ROOT_CUTOUT * DA4002_RADIUS, DA4002_RADIUS, n_elements)
    x = r / DA4002_RADIUS
    chord = np.interp(x, geom[:, 0], geom[:, 1]) * DA4002_RADIUS
    twist = np.radians(np.interp(x, geom[:, 0], geom[:, 2]))
    table = read_xfoil_polars(sorted((folder / "polars").glob("*.pol")), "SDA1075")
    return Blade(2, DA4002_RADIUS, DA4002_ROOT_CUTOUT * DA4002_RADIUS, r, dr, chord, twist,
                 StationPolars.single(table, r.size))


def da4002_validation(folder: str | Path = DA4002_DIR, n_elements: int = 40) -> list[ValidationRow]:
    """Run :func:`solve_hover` on the DA4002 at every measured speed; no fitted factors."""
    folder = Path(folder)
    blade = da4002_blade(folder, n_elements)
    meas = np.loadtxt(folder / "static_hover.csv", delimiter=",", skiprows=1)
    i75 = int(np.argmin(np.abs(blade.r / blade.radius - 0.75)))
    rows = []
    for rpm, ct_m, cp_m in meas:
        sol = solve_hover(blade, rpm_to_omega(rpm), rho=RHO_SEA_LEVEL, nu=DA4002_NU)
        rows.append(ValidationRow(float(rpm), float(ct_m), float(cp_m), sol.ct_uiuc, sol.cp_uiuc,
                                  float(sol.reynolds[i75]), sol.n_stalled, sol.n_multiple,
                                  sol.n_failed))
    return rows
