"""Small argument checks shared at the public boundary (messages name the argument and the value)."""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Any, Literal, overload

import numpy as np

from tao_opt.evaluation import MAX_OBJECTIVE_MAGNITUDE

__all__ = [
    "check_flag",
    "check_int",
    "check_number",
    "check_noise_level",
    "check_file_path",
    "check_output_file",
    "is_finite_float",
    "is_plain_number",
]


def check_flag(name: str, value: Any) -> bool:
    """``value`` as a bool when it is one (Python or numpy).

    Raises:
        ValueError: anything else (``"no"``, 0, None), naming ``name``: a truthy string must not
            silently mean True.
    """
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


@overload
def check_int(
    name: str, value: Any, *, minimum: int | None = ..., maximum: int | None = ..., allow_none: Literal[False] = ...
) -> int: ...
@overload
def check_int(
    name: str, value: Any, *, minimum: int | None = ..., maximum: int | None = ..., allow_none: bool
) -> int | None: ...
def check_int(
    name: str, value: Any, *, minimum: int | None = None, maximum: int | None = None, allow_none: bool = False
) -> int | None:
    """``value`` as an ``int`` when it is an integer (Python or numpy, not a bool) in
    ``[minimum, maximum]`` (either end may be open: None), or None when ``allow_none``.

    Raises:
        ValueError: anything else (2.0, "3", True, an integer out of range), naming ``name`` and the value.
    """
    if value is None and allow_none:
        return None
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
    if ok and ((minimum is not None and value < minimum) or (maximum is not None and value > maximum)):
        ok = False
    if not ok:
        if maximum is not None:
            what = f"an integer in [{minimum}, {maximum}]" if minimum is not None else f"an integer <= {maximum}"
        else:
            what = "an integer" if minimum is None else f"an integer >= {minimum}"
        raise ValueError(f"{name} must be {what}{' or None' if allow_none else ''}, got {value!r}")
    return int(value)


@overload
def check_number(
    name: str,
    value: Any,
    *,
    minimum: float | None = ...,
    strict: bool = ...,
    allow_none: Literal[False] = ...,
    maximum: float | None = ...,
) -> float: ...
@overload
def check_number(
    name: str,
    value: Any,
    *,
    minimum: float | None = ...,
    strict: bool = ...,
    allow_none: bool,
    maximum: float | None = ...,
) -> float | None: ...
def check_number(
    name: str,
    value: Any,
    *,
    minimum: float | None = None,
    strict: bool = False,
    allow_none: bool = False,
    maximum: float | None = None,
) -> float | None:
    """``value`` as a ``float`` when it is a finite real number (not a bool) at least ``minimum`` and at most
    ``maximum`` (strictly between them when ``strict``), or None when ``allow_none``.

    Raises:
        ValueError: anything else (NaN, inf, "1", True, an int too large for a float64 such as
            ``10**400``, a number out of range), naming ``name``.
    """
    if value is None and allow_none:
        return None
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
    try:
        number = float(value) if ok else math.nan  # compared as float64: a float32 bound would overflow
    except OverflowError:  # a Python int beyond float64 (10**400): refused as not finite
        ok, number = False, math.nan
    ok = ok and math.isfinite(number)
    if ok and minimum is not None:
        ok = number > minimum if strict else number >= minimum
    if ok and maximum is not None:
        ok = number < maximum if strict else number <= maximum
    if not ok:
        bound = "" if minimum is None else f" {'>' if strict else '>='} {minimum:g}"
        bound += "" if maximum is None else f"{' and' if bound else ''} {'<' if strict else '<='} {maximum:g}"
        raise ValueError(f"{name} must be a finite number{bound}{' or None' if allow_none else ''}, got {value!r}")
    return number


def check_file_path(path: str | os.PathLike[str], argument: str) -> Path:
    """``path`` as a :class:`~pathlib.Path` naming a file (which need not exist yet).

    Raises:
        ValueError: an empty path, one that ends in no file name (``"."``, ``".."``, ``"/"``)
            or an existing folder, naming ``argument``.
    """
    p = Path(path)
    if str(path) == "" or p.name in ("", ".", "..") or p.is_dir():
        raise ValueError(f"{argument} must name a file, got {str(path)!r} (a folder or no file name)")
    return p


def check_output_file(path: str | os.PathLike[str], argument: str) -> Path:
    """The regular file an atomic write (a temporary file, then ``os.replace``) should replace.

    A symbolic link is followed, so the write goes to its target and the link stays.

    Raises:
        ValueError: as :func:`check_file_path`, or ``path`` (its target) exists and is not a
            regular file (a device, a pipe, a socket): replacing it would destroy it.
    """
    p = check_file_path(path, argument)
    if p.is_symlink() or p.exists():
        target = p.resolve()
        if target.exists() and not target.is_file():
            raise ValueError(f"{argument} {str(path)!r} is not a regular file (a device or a pipe); give a file name")
        return target
    return p


#: A plain decimal number as text: ASCII digits, optional sign, point and exponent, or inf/nan.
_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|[+-]?(?:inf|infinity|nan)", re.I)


def is_finite_float(value: Any) -> bool:
    """Whether the real number ``value`` is finite as a float64: NaN, infinities and ints beyond float64 (such
    as ``10**400``, for which ``math.isfinite`` raises OverflowError) are not."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def is_plain_number(text: str) -> bool:
    """Whether ``text`` (outer spaces ignored) is one plain number (``float()`` also takes
    ``"1_000"`` and non-ASCII digits, which a CSV cell or a solver's output should not hold)."""
    return _NUMBER.fullmatch(text.strip()) is not None


def check_noise_level(value: Any, name: str = "noise_level") -> float | None:
    """A known noise level N_L (objective units) as a ``float``, or None (unknown: estimated).

    Raises:
        ValueError: naming ``name``, when ``value`` is not a real number (a bool is not) in
            ``[0, MAX_OBJECTIVE_MAGNITUDE]``: negative, NaN, infinite, or beyond the largest
            objective value a run takes (its multiples would overflow in the analysis).
    """
    return check_number(name, value, minimum=0, maximum=MAX_OBJECTIVE_MAGNITUDE, allow_none=True)
