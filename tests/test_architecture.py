"""The shape of the code that CI keeps: small functions in the model core, no import cycle, no gait type
checks in the core. (The import contracts themselves are lint-imports', run by `make lint`.)

Each check reads the source (ast) or the import graph (grimp, the library import-linter is built on:
every import statement counts, those inside functions too) and names what it finds.
"""

from __future__ import annotations

import ast
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAX_FUNCTION_LINES = 80  # fmu/model
MAX_SERVICE_MODULE_LINES = 350


def _functions(folder: Path):
    for path in sorted(folder.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                yield path.relative_to(ROOT), node


def test_no_function_of_the_model_core_is_over_80_lines():
    long = [
        f"{path}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1} lines)"
        for path, node in _functions(ROOT / "fmu" / "model")
        if node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES
    ]
    assert not long, long


def test_no_module_of_the_service_is_over_350_lines():
    long = [
        f"{path.relative_to(ROOT)} ({n} lines)"
        for path in sorted((ROOT / "service").rglob("*.py"))
        if (n := len(path.read_text().splitlines())) > MAX_SERVICE_MODULE_LINES
    ]
    assert not long, long


def test_no_private_name_is_imported_across_packages():
    """A name with a leading underscore is its module's own: no module imports one from another part
    of the import root (the model, studies, FMU face, service, clients) nor do the tests."""
    found = []
    for path in sorted(
        [
            *ROOT.glob("fmu/**/*.py"),
            *ROOT.glob("service/**/*.py"),
            *ROOT.glob("clients/**/*.py"),
            *ROOT.glob("tests/**/*.py"),
        ]
    ):
        here = path.relative_to(ROOT).parts[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("flexswim."):
                there = node.module.split(".")[1]
                part = node.module.split(".")[2] if there == "fmu" and node.module.count(".") >= 2 else there
                mine = path.relative_to(ROOT).parts[1] if here == "fmu" else here
                if part != mine:
                    found += [
                        f"{path.relative_to(ROOT)}:{node.lineno} {node.module}.{a.name}"
                        for a in node.names
                        if a.name.startswith("_") and not a.name.startswith("__")
                    ]
    assert not found, found


def test_the_model_core_checks_no_gait_type():
    """What the simulation needs from a gait is the gaits.Gait protocol, never a concrete class."""
    hits = [
        f"{path.relative_to(ROOT)}:{i}"
        for path in sorted((ROOT / "fmu" / "model").rglob("*.py"))
        for i, line in enumerate(path.read_text().splitlines(), 1)
        if re.search(r"isinstance\(.*(TravellingWave|RigidPlate)", line)
    ]
    assert not hits, hits


def _cycles(graph) -> list[list[str]]:
    """The import graph's strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.find_modules_directly_imported_by(v):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    for module in sorted(graph.modules):
        if module not in index:
            visit(module)
    return found


class _Edges:
    """An import graph as {module: modules it imports}, with grimp's two methods _cycles uses."""

    def __init__(self, edges: dict[str, list[str]]):
        self.edges = edges
        self.modules = set(edges)

    def find_modules_directly_imported_by(self, module: str) -> set[str]:
        return set(self.edges[module])


def _import_graph() -> _Edges:
    """grimp's graph of the model, studies, FMU face, service and clients, built in a child process
    in .mypy/ (where flexswim is the namespace of those three folders: see pyproject, tool.mypy): the
    import root itself is the API's regular package, whose folder holds none of them."""
    pytest.importorskip("grimp")
    code = (
        "import grimp, json; g = grimp.build_graph('flexswim.fmu', 'flexswim.service', 'flexswim.clients');"
        "print(json.dumps({m: sorted(g.find_modules_directly_imported_by(m)) for m in g.modules}))"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT / ".mypy", env=env, capture_output=True, text=True, check=True
    )
    return _Edges(json.loads(out.stdout))


def test_no_import_cycle():
    graph = _import_graph()
    assert len(graph.modules) > 50  # the whole import root was read
    assert not _cycles(graph)


def test_the_cycle_finder_finds_a_cycle():
    """The check above can fail: a graph with a -> b -> c -> a and d -> a has the cycle {a, b, c}."""
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}

    class Graph:
        modules = set(edges)

        @staticmethod
        def find_modules_directly_imported_by(m):
            return edges[m]

    assert _cycles(Graph) == [["a", "b", "c"]]


def test_no_part_of_the_import_root_imports_its_api():
    """flexswim/ (the API) is the top: the model, studies, FMU face, service and clients import
    their own modules, never ``flexswim`` itself or ``flexswim.api`` (the FMU bundles the model alone)."""
    pattern = re.compile(
        r"^\s*(import flexswim\s*$|import flexswim\.api|from flexswim import|from flexswim\.api )"
    )
    hits = [
        f"{path.relative_to(ROOT)}:{n}"
        for folder in ("fmu", "service", "clients")
        for path in sorted((ROOT / folder).rglob("*.py"))
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if pattern.match(line)
    ]
    assert not hits, hits


def test_every_test_module_has_its_own_name():
    """The test folders are not packages: pytest imports each module by its file name, and of two with
    one name it collects only the first (tests/fmu/model/test_power.py went uncollected beside
    tests/fmu/fmi/test_power.py)."""
    names: dict[str, list[str]] = {}
    for path in sorted((ROOT / "tests").rglob("test_*.py")):
        names.setdefault(path.name, []).append(str(path.relative_to(ROOT)))
    assert not {n: p for n, p in names.items() if len(p) > 1}
