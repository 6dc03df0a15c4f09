"""The package order of the architecture: spatial < robots < grasping < perception < planning
< sim_cell < cell. A module imports only its own package and those below it, wherever the
import stands (top of the module, inside a function, under TYPE_CHECKING); no modules load
each other in a circle; benchmarks import no test fixtures."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ORDER: tuple[str, ...] = ("spatial", "robots", "grasping", "perception", "planning", "sim_cell", "cell")
RANK = {package: rank for rank, package in enumerate(ORDER)}


def _modules(package: str) -> list[Path]:
    return sorted((REPO / package).rglob("*.py"))


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imported_packages(path: Path) -> set[tuple[str, int]]:
    """(top-level package, line) of every absolute import in `path`, at any depth."""
    found: set[tuple[str, int]] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update((alias.name.split(".")[0], node.lineno) for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add((node.module.split(".")[0], node.lineno))
    return found


def upward_imports(package: str) -> list[str]:
    """Every import of a package above `package` in ORDER, as 'file:line imports name'."""
    bad = []
    for path in _modules(package):
        for imported, line in sorted(_imported_packages(path)):
            if imported in RANK and RANK[imported] > RANK[package]:
                bad.append(f"{path.relative_to(REPO)}:{line} imports {imported}")
    return bad


@pytest.mark.parametrize("package", ORDER)
def test_no_package_imports_one_above_it(package: str) -> None:
    assert upward_imports(package) == []


def test_benchmarks_import_no_test_fixtures() -> None:
    found = [
        f"{path.relative_to(REPO)}:{line}"
        for path in sorted((REPO / "benchmarks").rglob("*.py"))
        for imported, line in _imported_packages(path)
        if imported == "tests"
    ]
    assert found == []


def test_the_check_sees_an_upward_import(tmp_path: Path) -> None:
    module = tmp_path / "m.py"
    module.write_text("def f():\n    from cell.errors import CellError\n")
    assert ("cell", 2) in _imported_packages(module)


def _module_level_targets(path: Path, name: str) -> set[str]:
    """The project modules `path` imports when it is loaded (not inside functions, not under
    TYPE_CHECKING): `from a.b import c` targets a.b.c when that is a module, else a.b."""
    is_package = path.name == "__init__.py"
    targets: set[str] = set()

    def visit(statements: list[ast.stmt]) -> None:
        for node in statements:
            if isinstance(node, ast.If):
                if "TYPE_CHECKING" not in ast.unparse(node.test):
                    visit(node.body)
                visit(node.orelse)
            elif isinstance(node, ast.Try):
                for block in (node.body, node.orelse, node.finalbody, *(h.body for h in node.handlers)):
                    visit(block)
            elif isinstance(node, ast.Import):
                targets.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split(".") if is_package else name.split(".")[:-1]
                    module = ".".join(base[: len(base) - node.level + 1] + ([node.module] if node.module else []))
                else:
                    module = node.module or ""
                for alias in node.names:
                    sub = f"{module}.{alias.name}"
                    targets.add(sub if sub in MODULES else module)

    visit(ast.parse(path.read_text(), str(path)).body)
    return {t for t in targets if t in MODULES and t != name}


MODULES = {_module_name(path): path for package in ORDER for path in _modules(package)}


def import_circles() -> list[list[str]]:
    """The strongly connected groups (Tarjan) of more than one module in the load-time import graph."""
    graph = {name: _module_level_targets(path, name) for name, path in MODULES.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                circles.append(sorted(group))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(graph)))
    for v in graph:
        if v not in index:
            connect(v)
    return circles


def test_no_import_circle() -> None:
    assert import_circles() == []


def test_the_circle_check_sees_a_circle(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "a.py").write_text("import b\n")
    (tmp_path / "b.py").write_text("from a import x\n")
    monkeypatch.setattr(sys.modules[__name__], "MODULES", {"a": tmp_path / "a.py", "b": tmp_path / "b.py"})
    assert import_circles() == [["a", "b"]]
