"""Small argument checks shared at the public boundary (messages name the argument and the value)."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["check_flag", "check_file_path", "is_plain_number"]


def check_flag(name: str, value: Any) -> bool:
    """``value`` as a bool when it is one (Python or numpy).

    Raises:
        ValueError: anything else (``"no"``, 0, None), naming ``name``: a truthy string must not
            silently mean True.
    """
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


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


#: A plain decimal number as text: ASCII digits, optional sign, point and exponent, or inf/nan.
_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|[+-]?(?:inf|infinity|nan)", re.I)


def is_plain_number(text: str) -> bool:
    """Whether ``text`` (outer spaces ignored) is one plain number (``float()`` also takes
    ``"1_000"`` and non-ASCII digits, which a CSV cell or a solver's output should not hold)."""
    return _NUMBER.fullmatch(text.strip()) is not None
