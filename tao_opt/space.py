"""The search space: a box with one interval per design parameter.

All distances inside tao-opt are taken in *normalised* coordinates, where each
parameter is scaled to [0, 1] by its bounds, so that the topological analysis
does not depend on the units the user happens to work in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

__all__ = ["SearchSpace", "as_space", "max_width"]


def max_width(n_dims: int) -> float:
    """The widest parameter range (user units) whose distances over ``n_dims`` parameters float64 holds:
    ``fmax / sqrt(N)``, the bound of the analysis's own check on the data's columns."""
    return float(np.finfo(float).max) / math.sqrt(max(int(n_dims), 1))


@dataclass(frozen=True)
class SearchSpace:
    """Box bounds ``lower[i] <= x[i] <= upper[i]`` with optional parameter names.

    Build it with :meth:`from_bounds` (or :func:`as_space`), which validates the
    input. Units are the user's; :meth:`normalize` maps them to the unit box.

    Attributes:
        lower: lower bounds, shape ``(N,)``, user units.
        upper: upper bounds, shape ``(N,)``, user units.
        names: one name per parameter (``"x0"``, ``"x1"``, ... when not given).
    """

    lower: np.ndarray
    upper: np.ndarray
    names: tuple[str, ...]

    @classmethod
    def from_bounds(
        cls,
        bounds: Sequence[Sequence[float]] | Mapping[str, Sequence[float]],
        names: Sequence[str] | None = None,
    ) -> "SearchSpace":
        """Validate ``bounds`` and build the space.

        Args:
            bounds: a sequence of ``(lo, hi)`` pairs, one per parameter, or a
                mapping ``name -> (lo, hi)`` (insertion order is kept).
            names: parameter names, when ``bounds`` is a sequence.

        Raises:
            ValueError: no parameter, a pair that is not two numbers, a
                non-finite bound (or one too large for a float64, such as the int
                ``10**400``), ``lo >= hi``, a range wider than :func:`max_width`,
                duplicated names or a number of names that does not match. The
                message names the parameter.
        """
        return cls._build(bounds, names, check_width=True)

    @classmethod
    def _build(
        cls,
        bounds: Sequence[Sequence[float]] | Mapping[str, Sequence[float]],
        names: Sequence[str] | None,
        *,
        check_width: bool,
    ) -> "SearchSpace":
        if isinstance(bounds, Mapping):
            if names is not None:
                raise ValueError("give parameter names either as the keys of bounds or as names=, not both")
            names = [str(k) for k in bounds.keys()]
            pairs = list(bounds.values())
        else:
            try:
                pairs = list(bounds)
            except TypeError:
                raise ValueError(
                    f"bounds must be a sequence of (lo, hi) pairs or a mapping name -> (lo, hi), got {bounds!r}"
                ) from None
        if len(pairs) == 0:
            raise ValueError("bounds must hold at least one (lo, hi) pair, got none")
        if names is None:
            names = [f"x{i}" for i in range(len(pairs))]
        if isinstance(names, (str, bytes)):
            raise ValueError(f"names must be a sequence of strings, one per parameter, got the string {names!r}")
        names = [str(n) for n in names]
        if len(names) != len(pairs):
            raise ValueError(f"got {len(names)} parameter names for {len(pairs)} bounds")
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise ValueError(f"parameter names must be unique, repeated: {dup}")
        lower, upper = [], []
        widest = max_width(len(pairs))
        for name, pair in zip(names, pairs):
            lo, hi = _parse_pair(name, pair)
            if check_width and hi / 2 - lo / 2 > widest / 2:
                raise ValueError(
                    f"bounds of parameter {name!r} span ({lo!r}, {hi!r}), wider than the {widest:.6g} whose distances "
                    f"over N = {len(pairs)} parameters float64 can hold; scale the parameter"
                )
            lower.append(lo)
            upper.append(hi)
        lo_arr = np.array(lower, dtype=float)
        hi_arr = np.array(upper, dtype=float)
        lo_arr.setflags(write=False)
        hi_arr.setflags(write=False)
        return cls(lo_arr, hi_arr, tuple(names))

    @property
    def dim(self) -> int:
        """Number of parameters N."""
        return int(self.lower.size)

    @property
    def width(self) -> np.ndarray:
        """``upper - lower`` per parameter, user units."""
        return self.upper - self.lower

    def as_pairs(self) -> list[tuple[float, float]]:
        """The bounds as a list of ``(lo, hi)`` floats."""
        return [(float(a), float(b)) for a, b in zip(self.lower, self.upper)]

    def check_points(self, x: Any, *, argument: str = "x", inside: bool = False) -> np.ndarray:
        """Return ``x`` as a float array of shape ``(M, N)`` (a single point gives ``M = 1``).

        Raises:
            ValueError: wrong number of coordinates, non-finite coordinates (or ones too large for a
                float64, such as the int ``10**400``), or
                (with ``inside=True``) a coordinate outside its bounds; the
                message names the parameter.
        """
        try:
            arr = np.asarray(x, dtype=float)
        except OverflowError:  # a Python int beyond float64 (10**400)
            raise ValueError(f"{argument} must be finite numbers, got one too large for a float64: {x!r}") from None
        except (TypeError, ValueError):
            raise ValueError(f"{argument} must be numbers of shape (M, {self.dim}), got {x!r}") from None
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != self.dim:
            raise ValueError(
                f"{argument} must have {self.dim} coordinates ({', '.join(self.names)}), got shape {np.shape(x)}"
            )
        bad = ~np.isfinite(arr)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            raise ValueError(
                f"{argument}: parameter {self.names[col]!r} is {float(arr[row, col])!r} (row {row}); it must be finite"
            )
        if inside:
            tol = 1e-12 * self.width
            with np.errstate(over="ignore"):  # a bound at +-fmax: the tolerance beyond it is inf, as it should
                low = arr < self.lower - tol
                high = arr > self.upper + tol
            out = low | high
            if out.any():
                row, col = np.argwhere(out)[0]
                raise ValueError(
                    f"{argument}: parameter {self.names[col]!r} = {float(arr[row, col])!r} (row {row}) lies outside "
                    f"its bounds [{float(self.lower[col])!r}, {float(self.upper[col])!r}]"
                )
        return arr

    def normalize(self, x: np.ndarray) -> np.ndarray:
        """Map user units to the unit box: ``(x - lower) / (upper - lower)``."""
        return (np.asarray(x, dtype=float) - self.lower) / self.width

    def denormalize(self, u: np.ndarray) -> np.ndarray:
        """Map unit-box coordinates back to user units."""
        return self.lower + np.asarray(u, dtype=float) * self.width

    def clip(self, x: np.ndarray) -> np.ndarray:
        """Clip ``x`` (user units) to the box."""
        return np.clip(np.asarray(x, dtype=float), self.lower, self.upper)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (used to store and compare run settings)."""
        return {"names": list(self.names), "lower": self.lower.tolist(), "upper": self.upper.tolist()}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "SearchSpace":
        """Inverse of :meth:`to_dict`. A stored range wider than :func:`max_width` (an archive written before
        such boxes were refused) is read as it is, so that its data can still be opened and exported; an
        optimizer given it refuses it."""
        return cls._build(list(zip(data["lower"], data["upper"])), data["names"], check_width=False)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SearchSpace):
            return NotImplemented
        return (
            self.names == other.names
            and np.array_equal(self.lower, other.lower)
            and np.array_equal(self.upper, other.upper)
        )

    def __hash__(self) -> int:
        return hash((self.names, tuple(self.lower.tolist()), tuple(self.upper.tolist())))


def _parse_pair(name: str, pair: Any) -> tuple[float, float]:
    try:
        lo, hi = pair
        if any(isinstance(v, (str, bytes, bool, np.bool_)) for v in (lo, hi)):
            raise TypeError  # "0" or True are not bounds, though float() takes them
        lo, hi = float(lo), float(hi)
    except OverflowError:  # a Python int beyond float64 (10**400)
        raise ValueError(
            f"bounds of parameter {name!r} must be finite, got {pair!r} (too large for a float64)"
        ) from None
    except (TypeError, ValueError):
        raise ValueError(f"bounds of parameter {name!r} must be a pair of numbers (lo, hi), got {pair!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"bounds of parameter {name!r} must be finite, got ({lo!r}, {hi!r})")
    if not lo < hi:
        raise ValueError(f"bounds of parameter {name!r} need lo < hi, got ({lo!r}, {hi!r})")
    if not math.isfinite(hi - lo):
        raise ValueError(f"bounds of parameter {name!r} span more than float64 can hold: ({lo!r}, {hi!r})")
    return lo, hi


def as_space(
    bounds: "SearchSpace | Sequence[Sequence[float]] | Mapping[str, Sequence[float]]",
    names: Iterable[str] | None = None,
) -> SearchSpace:
    """Return ``bounds`` as a :class:`SearchSpace` (a space is returned as it is)."""
    if isinstance(bounds, SearchSpace):
        if names is not None and tuple(names) != bounds.names:
            raise ValueError("names= disagrees with the names of the given SearchSpace")
        return bounds
    return SearchSpace.from_bounds(bounds, names=None if names is None else list(names))
