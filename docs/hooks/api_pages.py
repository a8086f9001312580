"""MkDocs hook: one API reference page per public module, generated at build time.

Every module under ``tao_opt/`` and ``adapters/`` (installed as ``tao_opt.adapters``)
whose name does not start with an underscore gets ``api/<dotted.name>.md`` holding
``::: dotted.name`` (rendered by mkdocstrings from the docstrings); the pages are
added to the navigation under "API reference". A new module is documented without
editing anything here. ``api/tao_opt.md`` also lists every name of ``tao_opt.__all__``
with a link to its definition.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path
from typing import Any

from mkdocs.structure.files import File, Files

sys.path.insert(0, str(Path(__file__).resolve().parent))
from source_tree import source_tree  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SOURCES = (("tao_opt", ROOT / "tao_opt"), ("tao_opt.adapters", ROOT / "adapters"))
SKIP = {"tao_opt.adapters.__main__", "tao_opt.__main__"}


def public_modules() -> list[str]:
    """Dotted names of the public modules and packages, packages before their modules."""
    names: list[str] = []
    for package, folder in SOURCES:
        for path in sorted(folder.rglob("*.py")):
            rel = path.relative_to(folder).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            if any(p.startswith("_") for p in parts) or "hooks" in parts:
                continue
            if package == "tao_opt" and parts[:1] == ["adapters"]:
                continue
            name = ".".join([package, *parts])
            if name not in SKIP:
                names.append(name)
    return sorted(set(names), key=lambda n: (n != "tao_opt", n.split(".")))


def _module_file(dotted: str) -> Path | None:
    for package, folder in SOURCES:
        if dotted == package or dotted.startswith(package + "."):
            rel = Path(*dotted[len(package) :].lstrip(".").split(".")) if dotted != package else Path()
            for candidate in (folder / rel.with_suffix(".py"), folder / rel / "__init__.py"):
                if str(rel) not in ("", ".") and candidate.is_file():
                    return candidate
            if dotted == package:
                return folder / "__init__.py"
    return None


def _defined_in(dotted: str, name: str) -> bool:
    """Whether the module's source defines ``name`` at top level (a link target mkdocstrings can render)."""
    path = _module_file(dotted)
    if path is None:
        return False
    text = path.read_text(encoding="utf-8")
    return any(
        line.startswith((f"class {name}(", f"class {name}:", f"def {name}(", f"{name} =", f"{name}:"))
        for line in text.splitlines()
    )


def _defining_module(module: Any, name: str, hint: str | None) -> str | None:
    """The module that defines ``module.name`` (importing it; None when it cannot be resolved)."""
    try:
        obj = getattr(module, name)
    except Exception:  # an optional dependency missing: no link
        return hint if hint and _defined_in(hint, name) else None
    where = getattr(obj, "__module__", None) or hint
    if where and _defined_in(where, name):
        return where
    return hint if hint and _defined_in(hint, name) else None


def _names_index(package: str) -> str:
    """A table of the package's public names (``__all__``), each linked to the object it resolves to."""
    module = importlib.import_module(package)
    lazy = getattr(module, "_LAZY", {})
    lines = ["| name | defined in |", "| --- | --- |"]
    for name in getattr(module, "__all__", []):
        if name.startswith("__"):
            continue
        where = _defining_module(module, name, lazy.get(name))
        if where is None:
            lines.append(f"| `{package}.{name}` | |")
        else:
            lines.append(f"| [`{package}.{name}`][{where}.{name}] | [`{where}`][{where}] |")
    return "\n".join(lines) if len(lines) > 2 else "(no re-exported names)"


def is_package(name: str) -> bool:
    for package, folder in SOURCES:
        if name == package or name.startswith(package + "."):
            rel = name[len(package) :].lstrip(".").replace(".", "/")
            if (folder / rel / "__init__.py").is_file():
                return not (package == "tao_opt" and rel.startswith("adapters"))
    return False


def page_text(name: str) -> str:
    text = [f"# `{name}`", ""]
    if is_package(name):
        text += [
            "::: " + name,
            "    options:",
            "      members: false",
            "      show_root_heading: false",
            "",
            "## Public names",
            "",
            _names_index(name),
            "",
        ]
    else:
        text += ["::: " + name, ""]
    return "\n".join(text)


source_tree()  # at import, before any plugin reads ``paths``


def on_config(config: Any) -> Any:
    source_tree()
    nav = config.get("nav") or []
    pages = [{name: f"api/{name}.md"} for name in public_modules()]
    for entry in nav:
        if isinstance(entry, dict) and "API reference" in entry:
            entry["API reference"] = [{"Overview": "api/index.md"}, *pages]
    return config


def on_files(files: Files, config: Any) -> Files:
    for name in public_modules():
        files.append(File.generated(config, f"api/{name}.md", content=page_text(name)))
    return files
