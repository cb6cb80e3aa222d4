"""The tree's shape (docs/design.md): imports go one way, the core does no I/O, units stay small.

Read from the sources with ``ast`` (nothing is imported): every import, at module level or in a
function, under ``TYPE_CHECKING`` or not, is an arrow of the graph.
"""

from __future__ import annotations

import ast
import functools
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("gcs", "sim_backend")
MAX_FUNCTION_LINES = 80
MAX_FILE_LINES = 600
LONG_ON_PURPOSE = "Long on purpose:"  # what a longer unit's docstring (or its module's) says, and why

# The core: pure functions and small classes over arrays.
CORE = ("gcs.coverage", "gcs.control", "gcs.battery", "gcs.safety", "gcs.geodesy", "gcs.outline_limits")
# What the core may not import: files, sockets, processes, threads, the outputs' and the adapters'
# libraries.
IO_MODULES = {
    "os", "io", "sys", "json", "stat", "pathlib", "socket", "select", "selectors", "subprocess", "threading",
    "tempfile", "shutil", "urllib", "http", "yaml", "pydantic", "pymavlink", "mavsdk", "rerun", "pyarrow",
    "matplotlib", "rich", "dask", "distributed", "optuna",
}  # fmt: skip
# Each layer, and the layers it may import (a layer may always import itself).
LAYERS = {
    "core": set(),
    "sim_backend": {"core"},
    "gcs.config": {"core", "sim_backend"},
    "gcs.vehicles": {"core", "sim_backend", "gcs.config"},
    "gcs.mission": {"core", "gcs.config", "gcs.vehicles"},
    "gcs.record": {"core", "gcs.config", "gcs.mission", "gcs.vehicles"},
    "gcs.run": {"core", "sim_backend", "gcs.config", "gcs.vehicles", "gcs.mission", "gcs.record"},
    "gcs.study": {"core", "gcs.config", "gcs.run", "gcs.record"},
    "gcs.bench": {
        "core", "sim_backend", "gcs.config", "gcs.vehicles", "gcs.mission", "gcs.record", "gcs.run", "gcs.study",
    },
    "gcs.cli": {"core", "sim_backend", "gcs.config", "gcs.record", "gcs.run", "gcs.study", "gcs.bench"},
}  # fmt: skip


@functools.cache
def _modules() -> dict[str, tuple[Path, bool]]:
    """Every module of the tree: its file, and whether it is a package."""
    found = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            is_package = parts[-1] == "__init__"
            found[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return found


def _imports(name: str) -> tuple[set[str], set[str]]:
    """The tree's modules ``name`` imports, and the top-level names of everything else it imports."""
    modules = _modules()
    path, is_package = modules[name]
    here = name if is_package else name.rpartition(".")[0]
    ours, theirs = set(), set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = here.split(".")[: len(here.split(".")) - (node.level - 1)]
                base = ".".join([*up, base] if base else up)
            targets = [f"{base}.{alias.name}" for alias in node.names] + [base]
        else:
            continue
        for target in targets:
            while target and target not in modules:
                target = target.rpartition(".")[0]
            if target and target != name:
                ours.add(target)
        if isinstance(node, ast.Import):
            theirs |= {alias.name.split(".")[0] for alias in node.names}
        elif not node.level and node.module and node.module.split(".")[0] not in PACKAGES:
            theirs.add(node.module.split(".")[0])
    return ours, theirs


@functools.cache
def _graph() -> dict[str, set[str]]:
    """Module -> the tree's modules it imports (read when a test first asks: collection stays fast)."""
    return {name: _imports(name)[0] for name in _modules()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The graph's strongly connected components of more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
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

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _node(name: str) -> str:
    """A module's package; the root packages' own modules (gcs.cli, gcs.geodesy) stand alone."""
    if _modules()[name][1]:
        return name
    parent = name.rpartition(".")[0]
    return name if parent in PACKAGES else parent


def _layer(name: str) -> str | None:
    if name == "gcs":
        return None  # the package itself: its version, nothing else
    if any(name == core or name.startswith(core + ".") for core in CORE):
        return "core"
    for layer in sorted(LAYERS, key=len, reverse=True):
        if name == layer or name.startswith(layer + "."):
            return layer
    return "sim_backend" if name.startswith("sim_backend") else None


def test_no_module_imports_itself_round_a_cycle():
    assert _cycles(_graph()) == []


def test_no_package_imports_itself_round_a_cycle():
    packages: dict[str, set[str]] = defaultdict(set)
    for name, targets in _graph().items():
        packages[_node(name)] |= {_node(t) for t in targets} - {_node(name)}
    assert _cycles(packages) == []


def test_every_module_belongs_to_a_layer():
    assert [name for name in _modules() if name != "gcs" and _layer(name) is None] == []


def test_layers_import_only_the_layers_below_them():
    wrong = []
    for name, targets in _graph().items():
        mine = _layer(name)
        if mine is None:
            continue
        allowed = LAYERS[mine] | {mine}
        wrong += [f"{name} -> {t}" for t in sorted(targets) if _layer(t) is not None and _layer(t) not in allowed]
    assert wrong == []


def test_the_simulated_vehicles_never_read_a_fleet_file():
    reads = [
        f"{n} -> {t}"
        for n, ts in _graph().items()
        if n.startswith("sim_backend")
        for t in ts
        if t.startswith("gcs.config")
    ]
    assert reads == []


def test_the_core_does_no_io():
    io = {}
    for name in _modules():
        if _layer(name) == "core":
            used = _imports(name)[1] & IO_MODULES
            if used:
                io[name] = sorted(used)
    assert io == {}


def _says_why(node: ast.AST, module: ast.Module) -> bool:
    return LONG_ON_PURPOSE in (ast.get_docstring(node) or "") or LONG_ON_PURPOSE in (ast.get_docstring(module) or "")


def test_no_function_or_file_is_longer_than_a_reader_can_hold_unless_it_says_why():
    long = []
    for name, (path, _) in _modules().items():
        source = path.read_text()
        module = ast.parse(source)
        if source.count("\n") > MAX_FILE_LINES and not _says_why(module, module):
            long.append(f"{name}: {source.count(chr(10))} lines")
        for node in ast.walk(module):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES and not _says_why(node, module):
                    long.append(f"{name}.{node.name}: {lines} lines")
    assert long == []


def test_every_package_says_what_it_owns_and_may_import():
    packages = [(name, path) for name, (path, is_package) in _modules().items() if is_package]
    assert [name for name, path in packages if not ast.get_docstring(ast.parse(path.read_text()))] == []


def test_the_graph_sees_the_imports_it_checks():
    """The checks above are not vacuous: the graph has the arrows a reader sees."""
    assert "gcs.mission.manager" in _graph()["gcs.run.runner"] or "gcs.mission" in _graph()["gcs.run.runner"]
    assert "gcs.coverage.cvt" in _graph()["gcs.mission.targets"]
    assert _layer("gcs.mission.manager") == "gcs.mission" and _layer("gcs.coverage.cvt") == "core"
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert "pymavlink" in _imports("gcs.vehicles.mavlink.link")[1]
