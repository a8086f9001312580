"""Small argument checks shared at the public boundary (messages name the argument and the value)."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["check_flag", "check_file_path", "check_output_file", "is_plain_number"]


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


def is_plain_number(text: str) -> bool:
    """Whether ``text`` (outer spaces ignored) is one plain number (``float()`` also takes
    ``"1_000"`` and non-ASCII digits, which a CSV cell or a solver's output should not hold)."""
    return _NUMBER.fullmatch(text.strip()) is not None
