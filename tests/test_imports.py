"""The library's import graph, read from the source (``ast``, no import is run).

Every ``import`` / ``from ... import`` statement of every module under ``uah_jax/`` counts,
at any depth: a function-local import is still an edge, it only hides the cycle until the
function runs. An edge is the module a statement names: ``from uah_jax.threats.motion
import X`` is an edge to ``uah_jax.threats.motion`` only; ``from uah_jax.threats import X``
is an edge to the package ``uah_jax.threats`` (its ``__init__``) unless ``X`` is a
submodule, in which case it is an edge to that submodule. And since Python runs a
package's ``__init__`` before any of its modules, importing ``uah_jax.geo.build`` from
outside ``uah_jax.geo`` is an edge to ``uah_jax.geo`` too.

The rules (the layout shows the data flow, so a reader can follow a value down the
floors without climbing back up):

* a private module or private name (leading ``_``) of package ``P`` is imported only by
  modules inside ``P`` (``uah_jax._checks`` and ``uah_jax._io`` belong to the root, so
  the whole library may use them);
* no cycle between modules;
* no module of the library imports the root package ``uah_jax`` (its ``__init__``
  imports everything, so every such import is a cycle in waiting); submodules are
  imported by their own path.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = "uah_jax"
SRC = Path(__file__).resolve().parents[1] / ROOT


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(SRC.rglob("*.py"))}


MODULES = _modules()


def _is_package(name: str) -> bool:
    return MODULES.get(name, Path()).name == "__init__.py"


def _private(part: str) -> bool:
    return part.startswith("_") and not (part.startswith("__") and part.endswith("__"))


def _inside(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def _resolve_base(module: str, node: ast.ImportFrom) -> str:
    """The absolute module a ``from`` statement names (relative imports resolved)."""
    if not node.level:
        return node.module or ""
    pkg = module if _is_package(module) else module.rpartition(".")[0]
    for _ in range(node.level - 1):
        pkg = pkg.rpartition(".")[0]
    return f"{pkg}.{node.module}" if node.module else pkg


class Import:
    """One imported thing: the module it makes an edge to and, for a name that is not a
    module, that name."""

    def __init__(self, importer: str, line: int, target: str, name: str | None):
        self.importer, self.line, self.target, self.name = importer, line, target, name

    def where(self) -> str:
        return f"{MODULES[self.importer].relative_to(SRC.parent)}:{self.line}"

    def __repr__(self) -> str:
        what = self.target if self.name is None else f"{self.target}.{self.name}"
        return f"{self.where()} imports {what}"


def _imports() -> list[Import]:
    out = []
    for module, path in MODULES.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    if _inside(alias.name, ROOT):
                        out.append(Import(module, node.lineno, alias.name, None))
            elif isinstance(node, ast.ImportFrom):
                base = _resolve_base(module, node)
                if not _inside(base, ROOT):
                    continue
                for alias in node.names:
                    sub = f"{base}.{alias.name}"
                    if sub in MODULES:
                        out.append(Import(module, node.lineno, sub, None))
                    else:
                        out.append(Import(module, node.lineno, base, alias.name))
    return out


IMPORTS = _imports()


def _owner(module: str, index: int) -> str:
    """The package that owns the ``index``-th part of ``module``'s dotted name."""
    return ".".join(module.split(".")[:index])


def test_every_import_names_a_module_of_the_library():
    """Guards the resolution above: a typo or a moved module would hide edges."""
    missing = [imp for imp in IMPORTS if imp.target not in MODULES]
    assert missing == []


def test_no_private_import_across_packages():
    bad = []
    for imp in IMPORTS:
        parts = imp.target.split(".")
        for i, part in enumerate(parts):
            if _private(part) and not _inside(imp.importer, _owner(imp.target, i)):
                bad.append(f"{imp!r}: `{part}` is private to {_owner(imp.target, i)}")
        if imp.name is not None and _private(imp.name):
            pkg = imp.target if _is_package(imp.target) else imp.target.rpartition(".")[0]
            if not _inside(imp.importer, pkg):
                bad.append(f"{imp!r}: `{imp.name}` is private to {pkg}")
    assert bad == [], "private imports across packages:\n  " + "\n  ".join(bad)


def test_the_library_never_imports_its_root_package():
    bad = [repr(imp) for imp in IMPORTS if imp.target == ROOT and imp.importer != ROOT]
    assert bad == [], ("import the module itself, not the root package:\n  "
                       + "\n  ".join(bad))


def _graph() -> dict[str, set[str]]:
    """Module -> the modules importing it runs. Importing ``a.b.c`` runs the packages
    ``a.b``'s ``__init__`` first (Python imports parents before children), so that is an
    edge too — except the root's (every module is inside it) and a package the importer
    itself is inside (already running)."""
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for imp in IMPORTS:
        if imp.target not in MODULES:
            continue
        graph[imp.importer].add(imp.target)
        parts = imp.target.split(".")
        for i in range(2, len(parts)):
            parent = ".".join(parts[:i])
            if _is_package(parent) and not _inside(imp.importer, parent):
                graph[imp.importer].add(parent)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle (as a list of modules, first repeated last) per strongly connected
    component that has one (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    comps: list[set[str]] = []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = set()
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.add(w)
                    if w == v:
                        break
                if len(comp) > 1 or v in graph[v]:
                    comps.append(comp)
    out = []
    for comp in comps:
        start = min(comp)
        # shortest path from start back to start inside the component (BFS)
        prev: dict[str, str] = {}
        frontier = [start]
        found = None
        while frontier and found is None:
            nxt = []
            for v in frontier:
                for w in sorted(graph[v] & comp):
                    if w == start:
                        found = v
                        break
                    if w not in prev:
                        prev[w] = v
                        nxt.append(w)
                if found is not None:
                    break
            frontier = nxt
        path = [start]
        v = found
        while v != start:
            path.append(v)
            v = prev[v]
        path.append(start)
        path.reverse()
        out.append(path)
    return out


def _edge_lines(a: str, b: str) -> str:
    lines = sorted({imp.line for imp in IMPORTS if imp.importer == a and imp.target == b})
    return f"{MODULES[a].relative_to(SRC.parent)}:{','.join(map(str, lines))}"


def test_no_import_cycle():
    cycles = _cycles(_graph())
    msgs = []
    for cyc in cycles:
        msgs.append(" -> ".join(cyc) + "\n      via " + "; ".join(
            _edge_lines(a, b) for a, b in zip(cyc, cyc[1:])))
    assert cycles == [], "import cycles:\n  " + "\n  ".join(msgs)


@pytest.mark.parametrize("graph, want", [
    ({"a": {"b"}, "b": {"c"}, "c": set()}, []),
    ({"a": {"b"}, "b": {"c"}, "c": {"a"}}, [["a", "b", "c", "a"]]),
    ({"a": {"a"}}, [["a", "a"]]),
    ({"a": {"b"}, "b": {"a", "c"}, "c": {"d"}, "d": {"c"}}, [["c", "d", "c"], ["a", "b", "a"]]),
])
def test_the_cycle_finder_itself(graph, want):
    assert sorted(_cycles(graph)) == sorted(want)
