"""The package's structure, checked from its source (docs/architecture.md):

- no import cycle between apf_ocp's modules, counting function-level imports;
- no ``from .x import _name``: a private name is used only in its own module;
- no module over 400 lines;
- ``ocp.py`` and ``transcription.py`` import nothing from ``guidance``;
- only ``simulate.py`` advances the plant (``Model.step`` on numbers); the
  pseudo-obstacle fit's differentiable rollout calls it on symbols, to build a graph.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "apf_ocp"
MAX_LINES = 400


def modules() -> dict[str, Path]:
    """Dotted module name -> file, for every module of the package."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def resolve(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    """The absolute module an ImportFrom names (relative imports resolved)."""
    if node.level == 0:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports(name: str, path: Path, known: dict) -> list[tuple[str, list[str], int]]:
    """(imported module, names, line) for every import in the file, at any depth."""
    is_package = path.name == "__init__.py"
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(alias.name, [], node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            target = resolve(name, is_package, node)
            names = [alias.name for alias in node.names]
            # "from . import fields" imports the submodule apf_ocp.fields
            subs = [f"{target}.{n}" for n in names if f"{target}.{n}" in known]
            if subs:
                out += [(s, [], node.lineno) for s in subs]
                names = [n for n in names if f"{target}.{n}" not in known]
            if names or not subs:
                out.append((target, names, node.lineno))
    return out


def graph() -> dict[str, set[str]]:
    known = modules()
    edges = {}
    for name, path in known.items():
        targets = set()
        for target, _, _ in imports(name, path, known):
            # importing apf_ocp.a.b runs apf_ocp.a's __init__ too
            while target and target not in known and "." in target:
                target = target.rsplit(".", 1)[0]
            if target in known and target != name:
                targets.add(target)
        edges[name] = targets
    return edges


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    state, stack = {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == "open":
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = "done"
        return None

    for node in sorted(edges):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_the_cycle_finder_finds_a_cycle_and_accepts_a_tree():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_relative_imports_resolve_like_python():
    node = ast.parse("from ..model import Model").body[0]
    assert resolve("apf_ocp.guidance.hybrid", False, node) == "apf_ocp.model"
    node = ast.parse("from .apf import APFGuidance").body[0]
    assert resolve("apf_ocp.guidance", True, node) == "apf_ocp.guidance.apf"


def test_the_import_graph_sees_function_level_imports():
    edges = graph()
    assert "apf_ocp.model" in edges["apf_ocp.ocp_problem"]
    assert "apf_ocp.report" in edges["apf_ocp.cli"]  # imported inside a function
    assert len(edges) >= 20


def test_no_import_cycle_between_modules():
    cycle = find_cycle(graph())
    assert cycle is None, " -> ".join(cycle)


def test_no_private_name_is_imported_from_another_module():
    known = modules()
    bad = []
    for name, path in known.items():
        for target, names, line in imports(name, path, known):
            if target.startswith("apf_ocp") and target != name:
                bad += [f"{path.name}:{line}: from {target} import {n}" for n in names
                        if n.startswith("_") and not (n.startswith("__") and n.endswith("__"))]  # dunders are public
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("name", sorted(modules()))
def test_no_module_is_over_400_lines(name):
    lines = len(modules()[name].read_text().splitlines())
    assert lines <= MAX_LINES, f"{name}: {lines} lines"


@pytest.mark.parametrize("name", ["apf_ocp.ocp", "apf_ocp.ocp_problem", "apf_ocp.ocp_search", "apf_ocp.ocp_run",
                                  "apf_ocp.transcription"])
def test_ocp_and_transcription_import_nothing_from_guidance(name):
    known = modules()
    targets = [t for t, _, _ in imports(name, known[name], known)]
    assert not [t for t in targets if t.startswith("apf_ocp.guidance")], targets


def test_only_simulate_steps_the_plant():
    callers = set()
    for name, path in modules().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "step":
                callers.add(name)
    assert callers == {"apf_ocp.simulate", "apf_ocp.fitting"}, callers
