"""The package's structure, checked from its source (docs/architecture.md):

- the components (a subpackage, or a loose top-level module) follow the layer order that
  docs/architecture.md states: a component imports only from lower layers, counting
  function-level imports, so no two components import each other;
- no import cycle between apf_ocp's modules either;
- at most six loose top-level modules; at most 12 modules in a subpackage, each with a
  docstring that says its job and what it may import;
- no ``from .x import _name``: a private name is used only in its own module;
- no module over 400 lines;
- only ``sim/simulate.py`` advances the plant (``Model.step`` on numbers); the
  pseudo-obstacle fit's differentiable rollout calls it on symbols, to build a graph.

Every check is a function of a package folder, so it can be pointed at another tree
(``python tests/test_architecture.py /path/to/apf_ocp`` prints the violations).
"""
from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "apf_ocp"
DOC = PACKAGE.parent / "docs" / "architecture.md"
MAX_LINES = 400
MAX_LOOSE = 6
MAX_SUBMODULES = 12
FACADE = "apf_ocp"  # the package's __init__ (the public names) and __main__ sit above every layer


def modules(package: Path = PACKAGE) -> dict[str, Path]:
    """Dotted module name -> file, for every module of the package."""
    out = {}
    for path in sorted(package.rglob("*.py")):
        parts = list(path.relative_to(package.parent).with_suffix("").parts)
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
            # "from . import fields" (in apf_ocp/world/) imports the submodule apf_ocp.world.fields
            subs = [f"{target}.{n}" for n in names if f"{target}.{n}" in known]
            if subs:
                out += [(s, [], node.lineno) for s in subs]
                names = [n for n in names if f"{target}.{n}" not in known]
            if names or not subs:
                out.append((target, names, node.lineno))
    return out


def graph(package: Path = PACKAGE) -> dict[str, set[str]]:
    known = modules(package)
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


def component(module: str) -> str:
    """apf_ocp.world.fields -> "world"; apf_ocp.errors -> "errors"; apf_ocp, apf_ocp.__main__ -> FACADE."""
    parts = module.split(".")
    if len(parts) == 1 or parts[1] == "__main__":
        return FACADE
    return parts[1]


def component_graph(package: Path = PACKAGE) -> dict[str, set[str]]:
    """Component -> the other components it imports (modules' edges, grouped)."""
    out: dict[str, set[str]] = {}
    for module, targets in graph(package).items():
        mine = component(module)
        out.setdefault(mine, set()).update(component(t) for t in targets if component(t) != mine)
    return out


def documented_layers(doc: Path = DOC) -> list[list[str]]:
    """The layer table of docs/architecture.md: rows ``| N | `world/` ... |``, lowest first,
    each the components of one layer (``world/`` -> "world", ``errors.py`` -> "errors")."""
    rows = []
    for line in doc.read_text().splitlines():
        m = re.match(r"\|\s*(\d+)\s*\|([^|]*)\|", line)
        if m:
            names = re.findall(r"`([\w.]+?)(?:/|\.py)?`", m.group(2))
            rows.append((int(m.group(1)), names))
    assert [n for n, _ in rows] == list(range(len(rows))), "layers numbered 0, 1, 2, ... in order"
    return [names for _, names in rows]


def layer_violations(package: Path = PACKAGE, layers: list[list[str]] | None = None) -> list[str]:
    """Every import between components that does not go down the layer order (an unknown
    component is one too)."""
    layers = documented_layers() if layers is None else layers
    rank = {name: i for i, names in enumerate(layers) for name in names}
    rank[FACADE] = len(layers)
    bad = []
    for comp, targets in sorted(component_graph(package).items()):
        if comp not in rank:
            bad.append(f"{comp}: in no documented layer")
            continue
        for target in sorted(targets):
            if target not in rank:
                bad.append(f"{comp} -> {target}: {target} is in no documented layer")
            elif rank[target] >= rank[comp]:
                bad.append(f"{comp} (layer {rank[comp]}) imports {target} (layer {rank[target]})")
    return bad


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
    node = ast.parse("from ..model.model import Model").body[0]
    assert resolve("apf_ocp.guidance.hybrid", False, node) == "apf_ocp.model.model"
    node = ast.parse("from .apf import APFGuidance").body[0]
    assert resolve("apf_ocp.guidance", True, node) == "apf_ocp.guidance.apf"


def test_the_import_graph_sees_function_level_imports():
    edges = graph()
    assert "apf_ocp.model.model" in edges["apf_ocp.ocp.problem"]
    assert "apf_ocp.report.report" in edges["apf_ocp.cli.commands"]  # imported inside a function
    assert len(edges) >= 20


def test_no_import_cycle_between_modules():
    cycle = find_cycle(graph())
    assert cycle is None, " -> ".join(cycle)


def test_the_documented_layers_name_every_component_once():
    layers = documented_layers()
    names = [n for layer in layers for n in layer]
    assert len(names) == len(set(names)), names
    assert set(names) == set(component_graph()) - {FACADE}


def test_components_import_only_from_lower_layers():
    bad = layer_violations()
    assert not bad, "\n".join(bad)


def test_the_component_graph_is_acyclic():
    cycle = find_cycle(component_graph())
    assert cycle is None, " -> ".join(cycle)


def write_tree(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    return root / "apf_ocp"


def test_the_layer_check_finds_an_upward_import_a_loop_and_a_loose_module(tmp_path):
    """The guidance <-> initial-guess loop of the old tree, in miniature: guidance imports the
    OCP's guesses, which import guidance; and a top-level module in no layer."""
    package = write_tree(tmp_path, {
        "apf_ocp/__init__.py": "from .api import solve\n",
        "apf_ocp/api.py": "from .guidance.hybrid import run\n",
        "apf_ocp/guidance/__init__.py": '"""Laws."""\n',
        "apf_ocp/guidance/apf.py": "X = 1\n",
        "apf_ocp/guidance/hybrid.py": "def run():\n    from ..ocp.initial_guess import g\n",
        "apf_ocp/ocp/__init__.py": '"""OCP."""\n',
        "apf_ocp/ocp/initial_guess.py": "from ..guidance.apf import X\ng = X\n",
        "apf_ocp/stray.py": "from .api import solve\n",
    })
    layers = [["guidance"], ["ocp"], ["api"]]
    bad = layer_violations(package, layers)
    assert "guidance (layer 0) imports ocp (layer 1)" in bad
    assert "stray: in no documented layer" in bad
    assert find_cycle(component_graph(package)) == ["guidance", "ocp", "guidance"]
    assert layer_violations(package, [["guidance", "ocp"], ["api"], ["stray"]]) == [
        "guidance (layer 0) imports ocp (layer 0)", "ocp (layer 0) imports guidance (layer 0)"]
    assert layer_violations(package, [["guidance"], ["ocp"], ["api"], ["stray"]]) == [
        "guidance (layer 0) imports ocp (layer 1)"]


def test_at_most_six_loose_modules_at_the_top():
    loose = sorted(p.name for p in PACKAGE.glob("*.py") if p.name not in ("__init__.py", "__main__.py"))
    assert len(loose) <= MAX_LOOSE, loose


@pytest.mark.parametrize("package", sorted(p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()))
def test_every_subpackage_is_small_and_says_its_job(package):
    folder = PACKAGE / package
    submodules = [p for p in folder.glob("*.py") if p.name != "__init__.py"]
    assert len(submodules) <= MAX_SUBMODULES, sorted(p.name for p in submodules)
    assert not [p for p in folder.iterdir() if (p / "__init__.py").exists()], "one level of subpackages"
    doc = ast.get_docstring(ast.parse((folder / "__init__.py").read_text()))
    assert doc and len(doc.split()) >= 8, f"{package}/__init__.py: a docstring that says its job"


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


def test_only_simulate_steps_the_plant():
    callers = set()
    for name, path in modules().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "step":
                callers.add(name)
    assert callers == {"apf_ocp.sim.simulate", "apf_ocp.ocp.fitting"}, callers


def test_the_public_names_and_the_old_module_paths_import():
    import importlib

    import apf_ocp
    for name in apf_ocp.__all__:
        assert getattr(apf_ocp, name) is not None, name
    for old, new in [("vehicles", "world.vehicles"), ("potentials", "world.potentials"),
                     ("fields", "world.fields"), ("plots", "figures.plots")]:
        assert importlib.import_module(f"apf_ocp.{old}") is importlib.import_module(f"apf_ocp.{new}")
    from apf_ocp.vehicles import Motorboat
    assert Motorboat.__module__ == "apf_ocp.world.vehicles"
    assert callable(importlib.import_module("apf_ocp.codegen").generate)
    assert callable(importlib.import_module("apf_ocp.benchmark").load_spec)
    assert callable(apf_ocp.time_to_go)  # the function; its old module path still imports:
    from apf_ocp.time_to_go import TimeToGo, sustained_speed
    assert TimeToGo is apf_ocp.zermelo.field.TimeToGo and callable(sustained_speed)


def test_caches_on_disk_are_keyed_on_every_module_of_the_package(monkeypatch):
    """A C export's hash and a time-to-go field's file name change with the package's source:
    every module in every subpackage (a changed vehicle or field must compute them again), not
    only the cache's own folder."""
    import os

    import apf_ocp
    from apf_ocp import fingerprint
    from apf_ocp.codegen import manifest
    from apf_ocp.codegen.manifest import CodegenSettings
    from apf_ocp.zermelo import field
    walked = {os.path.relpath(os.path.join(root, f), PACKAGE).replace(os.sep, "/")
              for root, _, names in os.walk(PACKAGE) for f in names if f.endswith((".py", ".c"))}
    assert {p.relative_to(PACKAGE).as_posix() for p in fingerprint.source_files()} == walked
    assert {"world/vehicles.py", "zermelo/field.py", "zermelo/sweeps.c", "guidance/apf.py", "api.py"} <= walked
    sc = apf_ocp.load_scenario(PACKAGE.parent / "problems" / "thesis" / "motorboat.toml")
    keys = []
    for code in ("one source", "another source"):
        monkeypatch.setattr(fingerprint, "source_digest", lambda code=code: code)  # read at call time
        monkeypatch.setattr(manifest, "source_digest", lambda code=code: code)  # imported by name
        keys.append((field._disk_path(sc, (1.0, None, 1.0)), manifest.export_hash(sc, "apf", CodegenSettings())))
    assert keys[0][0] != keys[1][0] and keys[0][1] != keys[1][1]


def test_every_module_is_reachable_by_its_dotted_path():
    """``import apf_ocp.a.b as m`` walks attributes: no public name may shadow a subpackage or a
    module (apf_ocp.time_to_go is the function, so the field's subpackage is apf_ocp.zermelo;
    apf_ocp.codegen.build is the function, so the compiler's module is codegen/toolchain.py)."""
    import functools
    import importlib

    for name in modules():
        if name.endswith("__main__"):
            continue
        module = importlib.import_module(name)
        assert functools.reduce(getattr, name.split(".")[1:], importlib.import_module("apf_ocp")) is module, name


if __name__ == "__main__":  # python tests/test_architecture.py OTHER/apf_ocp
    where = Path(sys.argv[1]).resolve() if len(sys.argv) > 1 else PACKAGE
    found = layer_violations(where)
    cycle = find_cycle(component_graph(where))
    print("\n".join(found) or "no layer violation")
    print("component cycle:", " -> ".join(cycle) if cycle else "none")
    sys.exit(1 if found or cycle else 0)
