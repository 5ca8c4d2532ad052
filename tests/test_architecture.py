"""The layers, read from the source: every module's imports (``import x``, ``from x import y``,
relative ones resolved, those inside functions and ``TYPE_CHECKING`` blocks too) with ``ast``.

Rules (``docs/architecture.md#layers``):

- no import circle between modules;
- imports point down the layers: ``lsg_db`` <- ``dsl`` <- ``planner`` <- ``sim``/``adapters``,
  and ``sim`` imports none of ``lsg_db``, ``dsl``, ``planner`` (nor ``adapters``);
- no import of a private (``_name``) module or name from another package; within a package
  private modules are how it is built, but a private *name* stays in its module.

A failure prints each offending edge as ``file:line: importer -> imported``. Known violations in
files that another branch is fixing are strict xfails naming the file: when the fix lands the
test passes, the xfail turns into a failure and the integrator drops it.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("lsg_db", "dsl", "planner", "sim", "adapters")
#: What each package may import of the others.
ALLOWED: Mapping[str, frozenset[str]] = {
    "lsg_db": frozenset(),
    "dsl": frozenset({"lsg_db"}),
    "planner": frozenset({"lsg_db", "dsl"}),
    "sim": frozenset(),
    "adapters": frozenset({"lsg_db", "dsl", "planner", "sim"}),
}


@dataclass(frozen=True)
class Edge:
    """One import: ``importer`` imports module ``target`` (and ``name`` from it, if any)."""

    importer: str
    target: str
    name: str | None
    file: str
    line: int

    def __str__(self) -> str:
        what = self.target if self.name is None else f"{self.target}.{self.name}"
        return f"{self.file}:{self.line}: {self.importer} -> {what}"


def module_names(root: Path, packages: Iterable[str]) -> dict[str, Path]:
    """Every module of the packages under ``root``: dotted name -> file (a compiled module
    by its ``.pyi`` stub)."""
    out: dict[str, Path] = {}
    for package in packages:
        stubs = [p for p in (root / package).rglob("*.pyi") if not p.with_suffix(".py").exists()]
        for path in sorted([*(root / package).rglob("*.py"), *stubs]):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def _resolve(module: str, is_package: bool, level: int, target: str | None) -> str:
    base = module.split(".") if is_package else module.split(".")[:-1]
    if level > 1:
        base = base[: len(base) - (level - 1)]
    return ".".join([*base, *([target] if target else [])])


def import_edges(root: Path, packages: Iterable[str]) -> list[Edge]:
    """Every import inside the packages that lands in one of them."""
    modules = module_names(root, packages)
    tops = set(packages)
    edges: list[Edge] = []
    for module, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        rel = str(path.relative_to(root))
        is_package = path.name == "__init__.py"
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.split(".")[0] in tops:
                        edges.append(Edge(module, alias.name, None, rel, node.lineno))
            elif isinstance(node, ast.ImportFrom):
                target = (node.module or "") if node.level == 0 else _resolve(
                    module, is_package, node.level, node.module)
                for alias in node.names:
                    sub = f"{target}.{alias.name}" if target else alias.name
                    if sub.split(".")[0] not in tops:
                        continue
                    if sub in modules:  # `from pkg import submodule`
                        edges.append(Edge(module, sub, None, rel, node.lineno))
                    else:
                        edges.append(Edge(module, target, alias.name, rel, node.lineno))
    return edges


def _package(module: str) -> str:
    return module.split(".")[0]


def _is_private(part: str) -> bool:
    return part.startswith("_") and not (part.startswith("__") and part.endswith("__"))


def layer_violations(edges: Iterable[Edge]) -> list[Edge]:
    """Imports that point up (or across) the layers."""
    return [e for e in edges if _package(e.target) != _package(e.importer)
            and _package(e.target) not in ALLOWED[_package(e.importer)]]


def private_violations(edges: Iterable[Edge]) -> list[Edge]:
    """A private module or name of another package; a private name of another module."""
    def bad(e: Edge) -> bool:
        if e.target == e.importer:
            return False
        if _package(e.target) != _package(e.importer) and any(
                _is_private(p) for p in e.target.split(".")[1:]):
            return True
        return e.name is not None and _is_private(e.name)

    return [e for e in edges if bad(e)]


def _graph(edges: Iterable[Edge]) -> dict[str, dict[str, Edge]]:
    graph: dict[str, dict[str, Edge]] = {}
    for e in edges:
        if e.target != e.importer:
            graph.setdefault(e.importer, {}).setdefault(e.target, e)
            graph.setdefault(e.target, {})
    return graph


def circular_groups(edges: Iterable[Edge]) -> list[list[str]]:
    """The modules of each strongly connected group of two or more (Tarjan), sorted."""
    graph = _graph(edges)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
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
                groups.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(groups)


def import_cycles(edges: Iterable[Edge]) -> list[list[Edge]]:
    """One cycle (as its edges) per strongly connected group of modules."""
    edges = list(edges)
    graph = _graph(edges)
    cycles = []
    for group in circular_groups(edges):  # from the group's first module back to it
        members, start = set(group), group[0]
        path: list[Edge] = []
        seen = {start}

        def walk(v: str, path: list[Edge] = path, seen: set[str] = seen,
                 members: set[str] = members, start: str = start) -> bool:
            for w, e in sorted(graph[v].items()):
                if w == start:
                    path.append(e)
                    return True
                if w in members and w not in seen:
                    seen.add(w)
                    path.append(e)
                    if walk(w):
                        return True
                    path.pop()
            return False

        walk(start)
        cycles.append(path)
    return cycles


# ----------------------------------------------------------------------------- the checker
def _write(root: Path, files: Mapping[str, str]) -> None:
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)


def test_the_checker_finds_each_kind_of_bad_import(tmp_path: Path) -> None:
    """The rules catch a circle, an upward import and private imports (inside functions and
    relative ones too) in a made-up tree, and pass its good imports."""
    _write(tmp_path, {
        "lsg_db/__init__.py": "from ._store import Store\n",
        "lsg_db/_store.py": "Store = 1\n",
        "lsg_db/_util.py": "def g():\n    import planner\n",          # up, in a function
        "dsl/__init__.py": "from ._a import x\n",
        "dsl/_a.py": "from ._b import y\nimport lsg_db\nx = 1\n",
        "dsl/_b.py": "from . import _a\nfrom ._a import _hidden\n",   # circle, private name
        "planner/__init__.py": "from dsl._a import x\nfrom lsg_db import Store\n",
        "planner/_ext.pyi": "def f() -> None: ...\n",                 # a compiled module
        "planner/_use.py": "from . import _ext\n",
        "sim/__init__.py": "import planner\n",                        # sim imports nothing
        "sim/_x.py": "",
        "adapters/__init__.py": "import sim\ndef f():\n    from sim import _x\n",
    })
    edges = import_edges(tmp_path, PACKAGES)
    assert {str(e) for e in layer_violations(edges)} == {
        "lsg_db/_util.py:2: lsg_db._util -> planner", "sim/__init__.py:1: sim -> planner"}
    assert {str(e) for e in private_violations(edges)} == {
        "dsl/_b.py:2: dsl._b -> dsl._a._hidden",
        "planner/__init__.py:1: planner -> dsl._a.x",
        "adapters/__init__.py:3: adapters -> sim._x",
    }
    assert [[str(e) for e in c] for c in import_cycles(edges)] == [
        ["dsl/_a.py:1: dsl._a -> dsl._b.y", "dsl/_b.py:1: dsl._b -> dsl._a"]]
    # a compiled module (its stub) is a module of its package, not a name of the package
    assert ("planner._ext", None) in {(e.target, e.name) for e in edges
                                      if e.importer == "planner._use"}


# ----------------------------------------------------------------------------- the project
EDGES = import_edges(ROOT, PACKAGES)
FILES = sorted({str(p.relative_to(ROOT)) for p in module_names(ROOT, PACKAGES).values()})

#: Violations in files other branches own, expected to be fixed there: file -> reason.
KNOWN_PRIVATE: Mapping[str, str] = {}
KNOWN_LAYER: Mapping[str, str] = {}
#: Known circles (their modules) in files other branches own -> reason.
KNOWN_CYCLES: Mapping[frozenset[str], str] = {}


def _per_file(known: Mapping[str, str]) -> list[object]:
    return [pytest.param(f, marks=pytest.mark.xfail(strict=True, reason=known[f]))
            if f in known else f for f in FILES]


def test_the_scan_sees_the_packages() -> None:
    """A guard against a scan that finds nothing: the known cross-package edges are there."""
    assert len(FILES) > 30
    assert any(e.importer.startswith("dsl") and e.target == "lsg_db" for e in EDGES)
    assert any(e.importer == "adapters._console" and e.target == "dsl" for e in EDGES)


def test_no_import_circles() -> None:
    cycles = [c for g, c in zip(circular_groups(EDGES), import_cycles(EDGES), strict=True)
              if frozenset(g) not in KNOWN_CYCLES]
    assert not cycles, "import circles:\n" + "\n\n".join("\n".join(map(str, c)) for c in cycles)


@pytest.mark.parametrize("group", [
    pytest.param(group, id="+".join(sorted(group)),
                 marks=pytest.mark.xfail(strict=True, reason=reason))
    for group, reason in KNOWN_CYCLES.items()])
def test_known_circle_is_gone(group: frozenset[str]) -> None:
    """Fails (as expected) while the known circle is there; passes, and so breaks its strict
    xfail, once the owner's fix lands."""
    assert all(frozenset(g) != group for g in circular_groups(EDGES))


@pytest.mark.parametrize("file", _per_file(KNOWN_LAYER))
def test_imports_point_down_the_layers(file: str) -> None:
    bad = [e for e in layer_violations(EDGES) if e.file == file]
    assert not bad, "imports up the layers:\n" + "\n".join(map(str, bad))


@pytest.mark.parametrize("file", _per_file(KNOWN_PRIVATE))
def test_no_private_imports_across_packages_or_names_across_modules(file: str) -> None:
    bad = [e for e in private_violations(EDGES) if e.file == file]
    assert not bad, "private imports:\n" + "\n".join(map(str, bad))
