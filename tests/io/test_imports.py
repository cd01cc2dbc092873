"""The import graph of the I/O rooms, read from the source: data flows one way.

A module never imports the CLI; nothing in ``io`` imports the batch, the stream or the CLI
(they stand on it); no circle runs through ``io``, ``stream``, ``batch``, ``profiles`` or the
CLI; the package fronts only gather names.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src"
PACKAGE = SRC / "reflectfilter"


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(SRC).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


MODULES = _modules()


def _target(name: str) -> str:
    """The module an imported name lives in (``a.b.c`` → ``a.b`` when ``c`` is no module)."""
    while name not in MODULES and "." in name:
        name = name.rsplit(".", 1)[0]
    return name


def _imports(path: Path) -> set[str]:
    """Every reflectfilter module ``path`` imports, at the top, in functions or for typing."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.split(".")[0] == "reflectfilter":
                out |= {_target(f"{node.module}.{a.name}") for a in node.names}
        elif isinstance(node, ast.Import):
            out |= {_target(a.name) for a in node.names if a.name.startswith("reflectfilter")}
    return out


GRAPH = {name: _imports(path) - {name} for name, path in MODULES.items()}
OURS = ("reflectfilter.io", "reflectfilter.stream", "reflectfilter.batch")
OURS += ("reflectfilter.profiles", "reflectfilter.cli")


def _ours(name: str) -> bool:
    return any(name == p or name.startswith(p + ".") for p in OURS)


def test_the_graph_is_read() -> None:
    # A known arrow of each kind: top-level, inside a function, for typing only.
    assert "reflectfilter.io.formats" in GRAPH["reflectfilter.io.sources"]
    assert "reflectfilter.io.bag.read" in GRAPH["reflectfilter.io.sources"]
    assert "reflectfilter.pipeline" in GRAPH["reflectfilter.io.markers"]


def test_nothing_imports_the_cli() -> None:
    assert [m for m, deps in GRAPH.items() if "reflectfilter.cli" in deps] == []


@pytest.mark.parametrize(
    "above", ["reflectfilter.cli", "reflectfilter.batch", "reflectfilter.stream"]
)
def test_io_does_not_import_what_stands_on_it(above: str) -> None:
    io = [m for m in GRAPH if m.startswith("reflectfilter.io")]
    assert [m for m in io if above in GRAPH[m]] == []


def test_no_circle_runs_through_the_io_rooms() -> None:
    def reaches(start: str, goal: str) -> bool:
        seen, todo = set(), list(GRAPH[start])
        while todo:
            m = todo.pop()
            if m == goal:
                return True
            if m not in seen:
                seen.add(m)
                todo.extend(GRAPH.get(m, ()))
        return False

    circles = [(a, b) for a in GRAPH if _ours(a) for b in GRAPH[a] if reaches(b, a)]
    assert circles == []


@pytest.mark.parametrize("front", ["reflectfilter.io", "reflectfilter.io.bag"])
def test_package_fronts_only_gather_names(front: str) -> None:
    tree = ast.parse(MODULES[front].read_text(encoding="utf-8"))
    kinds = {type(node).__name__ for node in tree.body[1:]}  # after the docstring
    assert kinds <= {"ImportFrom", "Assign"}
