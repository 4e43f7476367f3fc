"""The import structure the layout promises: the layers of atpid/ and pipelines/ import only
downwards, no import circle, and no import inside a function except of an optional heavy
dependency (rerun, submitit, matplotlib, psutil; atpid.recording, which imports rerun)."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# Lowest first: a module may import from its own layer and the ones before it, never after.
LAYERS = [
    ["atpid.settings", "atpid.ranges", "atpid.files"],
    ["atpid.model"],
    ["atpid.learned.predictor"],
    ["atpid.decision"],
    ["atpid.learned.labels", "atpid.control"],
    ["atpid.operating_point"],
    ["atpid.recording", "atpid"],
    ["pipelines", "pipelines.engine"],
    ["hydra_plugins", "pipelines.sweep"],
    ["pipelines.report", "pipelines.studies", "pipelines.tools"],
    ["pipelines.benchmark"],
]
HEAVY = ("rerun", "submitit", "matplotlib", "psutil", "atpid.recording")


def modules() -> dict[str, Path]:
    out = {}
    for top in ("atpid", "pipelines", "hydra_plugins"):
        for path in (ROOT / top).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = path
    return out


def layer(name: str) -> int:
    """The layer of a module: that of the longest prefix listed."""
    best, found = -1, None
    for i, names in enumerate(LAYERS):
        for prefix in names:
            if (name == prefix or name.startswith(prefix + ".")) and len(prefix) > best:
                best, found = len(prefix), i
    assert found is not None, f"{name}: in no layer"
    return found


def imports(path: Path) -> list[tuple[str, bool, int]]:
    """(module imported, inside a function, line) for each project import of a file."""
    tree = ast.parse(path.read_text())
    inner = {
        id(n)
        for f in ast.walk(tree)
        if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
        for n in ast.walk(f)
        if isinstance(n, (ast.Import, ast.ImportFrom))
    }
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path}:{node.lineno}: a relative import"
            names = [node.module]
            if node.module in ("atpid", "pipelines") or node.module.endswith((".engine", ".decision", ".model")):
                names += [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        for name in names:
            found.append((name, id(node) in inner, node.lineno))
    return found


MODULES = modules()


def test_every_module_sits_in_a_layer():
    for name in MODULES:
        layer(name)


@pytest.mark.parametrize("name", sorted(MODULES))
def test_a_module_imports_no_higher_layer_and_nothing_inside_a_function(name):
    own = layer(name)
    for imported, inside, line in imports(MODULES[name]):
        if inside:
            assert imported.startswith(HEAVY), f"{name}:{line} imports {imported} inside a function"
        if imported in MODULES and not imported.startswith(HEAVY):
            assert layer(imported) <= own, f"{name}:{line} imports {imported}, a higher layer"


def test_no_import_circle():
    graph = {
        name: {m for m, inside, _ in imports(path) if m in MODULES and m != name and not inside}
        for name, path in MODULES.items()
    }
    # a package's __init__ importing its own modules is no circle: they reach it as a parent
    for name in graph:
        graph[name] = {m for m in graph[name] if not (name.startswith(m + ".") and m != "atpid")}
    state: dict[str, int] = {}

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                raise AssertionError("import circle: " + " -> ".join([*path[path.index(nxt) :], nxt]))
            if nxt not in state:
                visit(nxt, [*path, nxt])
        state[node] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])
