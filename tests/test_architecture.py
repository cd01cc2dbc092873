"""The package's layout as a rule: modules import only downwards, and stay small.

Think of the packages as floors. Each stands above what it imports, so data flows one way
and a reader can find which room a change belongs in. The graph is read from the sources
(every ``import`` of a ``reflectfilter`` module, at any depth of the file, type-checking
imports included), without importing anything.
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "reflectfilter"

#: The floors, lowest first; a module may import from its own floor's package or below.
FLOORS: tuple[tuple[str, ...], ...] = (
    ("errors", "labels"),
    ("scan", "config"),
    ("profiles", "spatial"),
    ("prefilter",),
    ("io",),
    ("postfilter",),
    ("sim",),
    ("eval",),
    ("stream", "batch", "node", "view"),
    ("demo",),
    ("cli",),
    ("",),  # the package itself: its API re-exports from any floor
)
#: About 500 lines: a module longer than this holds more than one job.
MAX_LINES = 520


def _modules() -> dict[str, Path]:
    out: dict[str, Path] = {}
    for path in SRC.rglob("*.py"):
        parts = path.relative_to(SRC).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(("reflectfilter", *parts))] = path
    return out


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            for a in node.names:
                sub = f"{module}.{a.name}"
                found.add(sub if sub in modules else module)
    return {m for m in found if m in modules and m != name}


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def _floor(module: str) -> int:
    top = module.split(".")[1] if "." in module else ""
    for level, names in enumerate(FLOORS):
        if top in names:
            return level
    raise AssertionError(f"{module}: its package is on no floor of FLOORS")


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_graph_is_read() -> None:
    graph = _graph()
    assert "reflectfilter.prefilter.separate" in graph["reflectfilter.prefilter.pipeline"]
    assert "reflectfilter.spatial.geometry" in graph["reflectfilter.prefilter.objects"]


def test_no_import_circle() -> None:
    assert _cycles(_graph()) == []


def test_no_import_runs_back_up() -> None:
    upward = [f"{a} → {b}" for a, deps in _graph().items() for b in deps if _floor(b) > _floor(a)]
    assert upward == []


def test_the_scan_path_follows_the_paper() -> None:
    """Algorithm 1 strings the stages together; Algorithm 2 is one module that finds the
    objects itself; cleanScanTuple only labels."""
    graph = _graph()
    pipeline = graph["reflectfilter.prefilter.pipeline"]
    assert "reflectfilter.prefilter.objects" in pipeline
    assert not {"reflectfilter.prefilter.checks", "reflectfilter.prefilter.decision"} & pipeline
    separate = graph["reflectfilter.prefilter.separate"]
    assert {"reflectfilter.prefilter.decision", "reflectfilter.prefilter.checks"} <= separate
    assert graph["reflectfilter.prefilter.clean"] <= {
        "reflectfilter.labels",
        "reflectfilter.prefilter.objects",
        "reflectfilter.spatial.geometry",
    }


def test_modules_stay_small() -> None:
    long = {
        name: n
        for name, path in _modules().items()
        if (n := len(path.read_text(encoding="utf-8").splitlines())) > MAX_LINES
    }
    assert long == {}


def test_package_fronts_only_gather_names() -> None:
    """A package's ``__init__`` re-exports; the work lives in the modules it names."""
    fronts = [p for p in SRC.rglob("__init__.py") if p.parent != SRC]
    assert fronts
    for path in fronts:
        tree = ast.parse(path.read_text(encoding="utf-8"))
        body = tree.body[1:] if ast.get_docstring(tree) is not None else tree.body
        kinds = {type(node).__name__ for node in body}
        assert kinds <= {"ImportFrom", "Import", "Assign"}, path
