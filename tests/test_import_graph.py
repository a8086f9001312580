"""The package's import graph: no module-level cycle, no hidden (function-level) import of tao_opt."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Modules still allowed a function-level ``from tao_opt... import``, with the module they import.
#: Each entry is a cycle or a heavy import not yet removed; the list only shrinks.
ALLOWED_LAZY = {
    ("tao_opt.archive.core", "tao_opt.analysis"),
    ("tao_opt.archive.core", "tao_opt.archive.csvio"),
    ("tao_opt.adapters", "tao_opt.adapters.dask"),  # the package's lazy attribute access (PEP 562)
    ("tao_opt.adapters", "tao_opt.adapters.deap_bridge"),
    ("tao_opt.adapters", "tao_opt.adapters.evaluators"),
    ("tao_opt.adapters", "tao_opt.adapters.executors"),
    ("tao_opt.adapters", "tao_opt.adapters.external"),
    ("tao_opt.adapters", "tao_opt.adapters.runner"),
    ("tao_opt.adapters", "tao_opt.adapters.stoppers"),
    ("tao_opt.adapters.deap_bridge", "tao_opt.analysis"),
    ("tao_opt.adapters.runner", "tao_opt.adapters.dask"),  # only for a dask Client: dask is optional
    ("tao_opt.report", "tao_opt.decisions"),
    ("tao_opt.plots", "tao_opt.topology.mds"),
    ("tao_opt.cli", "tao_opt"),  # the command line imports what a subcommand needs, when it runs
    ("tao_opt.cli", "tao_opt.analysis"),
    ("tao_opt.cli", "tao_opt.archive.csvio"),
    ("tao_opt.cli", "tao_opt.archive"),
    ("tao_opt.cli", "tao_opt.decisions"),
    ("tao_opt.cli", "tao_opt.plots"),
    ("tao_opt.cli", "tao_opt.progress"),
    ("tao_opt.cli", "tao_opt.report"),
    ("tao_opt.cli", "tao_opt.space"),
}


def _modules():
    """``{module name: path}`` for tao_opt and the adapters (installed as tao_opt.adapters)."""
    found = {}
    for base, package in ((ROOT / "tao_opt", "tao_opt"), (ROOT / "adapters", "tao_opt.adapters")):
        for path in base.rglob("*.py"):
            parts = list(path.relative_to(base).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            found[".".join([package, *parts])] = path
    return found


def _resolve(module, node, is_package):
    if node.level == 0:
        return node.module or ""
    base = module.split(".")
    base = base if is_package else base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(modules):
    """(module-level edges, function-level imports) among tao_opt modules."""
    edges, lazy = {}, set()
    for name, path in modules.items():
        tree = ast.parse(path.read_text(), str(path))
        is_package = path.name == "__init__.py"
        top = set()

        def targets(node):
            if isinstance(node, ast.Import):
                return [a.name for a in node.names]
            target = _resolve(name, node, is_package)
            out = [target]
            out += [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in modules]
            return out

        def visit(node, nested, guarded):
            for child in ast.iter_child_nodes(node):
                if isinstance(child, (ast.Import, ast.ImportFrom)):
                    for t in targets(child):
                        if not t.startswith("tao_opt"):
                            continue
                        if nested:
                            lazy.add((name, t))
                        elif not guarded:
                            top.add(t)
                elif isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                    visit(child, True, guarded)
                elif isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                    visit(child, nested, True)
                else:
                    visit(child, nested, guarded)

        visit(tree, False, False)
        edges[name] = {t if t in modules else _package_of(t, modules) for t in top} - {name, None}
    return edges, lazy


def _package_of(target, modules):
    while target and target not in modules:
        target = target.rpartition(".")[0]
    return target or None


def _cycle(edges):
    """One cycle of the graph as a list of modules, or None."""
    state = {}
    stack = []

    def dfs(node):
        state[node] = 1
        stack.append(node)
        for nxt in sorted(edges.get(node, ())):
            # a module imports its package's __init__ first; that is not a cycle of its own
            if state.get(nxt) == 1:
                if node.startswith(nxt + "."):
                    continue
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = dfs(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(edges):
        if node not in state:
            found = dfs(node)
            if found:
                return found
    return None


def test_no_module_level_import_cycle():
    edges, _ = _imports(_modules())
    assert _cycle(edges) is None, " -> ".join(_cycle(edges))


def test_no_function_level_import_of_tao_opt_beyond_the_allow_list():
    _, lazy = _imports(_modules())
    extra = sorted(pair for pair in lazy if pair not in ALLOWED_LAZY)
    assert not extra, f"function-level imports of tao_opt (move them to module level, or break the cycle): {extra}"


def test_the_checker_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None
