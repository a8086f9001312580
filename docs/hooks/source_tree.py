"""Lay out the package as it is installed, for static readers (mkdocstrings' griffe, mypy).

setup.cfg installs the top-level ``adapters/`` folder as ``tao_opt.adapters``; a reader of the
source tree cannot see that mapping (and setuptools' editable install provides it through an
import hook that such readers do not run). This script builds ``build/api-src/tao_opt``: symbolic
links to every entry of ``tao_opt/`` plus ``adapters`` -> ``adapters/``. mkdocs.yml
(``paths: [build/api-src]``) and pyproject.toml (``mypy_path``) read the package from there.

    python docs/hooks/source_tree.py      # before `mypy`; `mkdocs build` runs it by itself
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
API_SRC = ROOT / "build" / "api-src"


def source_tree() -> Path:
    """(Re)build ``build/api-src/tao_opt`` and return ``build/api-src``."""
    package = API_SRC / "tao_opt"
    package.mkdir(parents=True, exist_ok=True)
    for link in package.iterdir():
        if link.is_symlink():
            link.unlink()
    for item in sorted((ROOT / "tao_opt").iterdir()):
        if item.name != "adapters" and not item.name.startswith((".", "__pycache__")):
            (package / item.name).symlink_to(item)
    (package / "adapters").symlink_to(ROOT / "adapters")
    return API_SRC


if __name__ == "__main__":
    print(source_tree())
