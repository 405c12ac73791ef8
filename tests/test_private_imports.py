"""Module hygiene: no module imports another module's private names, and the core has no import cycle.

A leading underscore marks a name as private to its module; helpers shared across modules get a
public name in the module that owns them (e.g. :mod:`ilqg_envs.core.validation`,
:mod:`ilqg_envs.core.linalg`).  Every ``from X import _y`` (module-level or inside a function) of
the project's own code is read with :mod:`ast`.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCANNED = ("ilqg_envs", "baselines", "scripts", "tests")
PROJECT = ("ilqg_envs", "baselines", "scripts", "tests")


def _module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _resolve(path: Path, node: ast.ImportFrom, root: Path = ROOT) -> str:
    if not node.level:
        return node.module or ""
    name = _module_name(path, root)
    base = (name if path.name == "__init__.py" else name.rpartition(".")[0]).split(".")
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def private_imports(paths, root: Path = ROOT):
    """(file:line, module, name) for every import of a private name from a project module."""
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if not isinstance(node, ast.ImportFrom):
                continue
            mod = _resolve(path, node, root)
            if mod.split(".")[0] not in PROJECT:
                continue  # third-party privates (e.g. scipy's LAPACK wrappers) are not ours to rename
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.startswith("__"):
                    yield f"{path.relative_to(root)}:{node.lineno}", mod, alias.name


def _files():
    return sorted(p for d in SCANNED for p in (ROOT / d).rglob("*.py"))


def test_no_module_imports_a_private_name_of_another():
    bad = [f"{where} imports {name} from {mod}" for where, mod, name in private_imports(_files())]
    assert not bad, "\n".join(bad)


def test_the_checker_sees_a_private_import(tmp_path):
    probe = tmp_path / "ilqg_envs" / "core" / "_private_import_probe.py"  # never in the source tree
    probe.parent.mkdir(parents=True)
    probe.write_text(
        "from .nash import solve_nash\n\n\ndef f():\n    from .evaluate import _propagate\n"
    )
    found = list(private_imports([probe], root=tmp_path))
    assert [(m, n) for _, m, n in found] == [("ilqg_envs.core.evaluate", "_propagate")]


def _core_graph():
    """Module -> set of core modules it imports (any import statement, lazy ones included)."""
    core = ROOT / "ilqg_envs" / "core"
    graph = {}
    for path in sorted(core.rglob("*.py")):
        name = _module_name(path)
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom):
                mod = _resolve(path, node)
                targets = [mod] + ([f"{mod}.{a.name}" for a in node.names] if node.level else [])
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            deps.update(t for t in targets if t.startswith("ilqg_envs.core."))
        graph[name] = deps
    # an import of a package's submodule also runs the package __init__; only edges between modules count
    return {k: {d for d in v if d in graph and d != k} for k, v in graph.items()}


def _cycle(graph):
    state, stack = {}, []

    def visit(u):
        state[u] = 1
        stack.append(u)
        for v in sorted(graph[u]):
            if state.get(v) == 1:
                return stack[stack.index(v) :] + [v]
            if v not in state:
                found = visit(v)
                if found:
                    return found
        stack.pop()
        state[u] = 2
        return None

    for u in sorted(graph):
        if u not in state:
            found = visit(u)
            if found:
                return found
    return None


def _package_edges_removed(graph):
    """Drop edges from a module to the __init__ of a package that contains it (its own package)."""
    return {k: {d for d in v if not k.startswith(d + ".")} for k, v in graph.items()}


def test_the_core_has_no_import_cycle():
    cycle = _cycle(_package_edges_removed(_core_graph()))
    assert cycle is None, " -> ".join(cycle)


def test_the_cycle_checker_sees_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


@pytest.mark.parametrize("name", ["nash_gap", "others_fixed", "best_response_costs"])
def test_moved_names_say_where_they_went(name):
    import ilqg_envs.core.evaluate as ev

    with pytest.raises(AttributeError, match="ilqg_envs.core.best_response"):
        getattr(ev, name)
