"""Architecture rules of the ``raptor`` package, checked on its source with :mod:`ast` (no module
is imported or executed).

* **No import cycle** among raptor's modules. An import counts when it runs while its module is
  being imported: ``import`` / ``from ... import`` statements at module level, also inside
  module-level ``if`` / ``try`` / ``with`` blocks and class bodies. Imports under
  ``if TYPE_CHECKING:`` (their ``else`` branch does count) and imports inside functions and
  methods (lazy imports) do not count. ``from pkg import name`` depends on the submodule
  ``pkg.name`` when that is a module, else on ``pkg`` itself; the parent packages that Python
  initialises on the way are not counted (a package's ``__init__`` re-exporting its submodules
  is not a cycle).
* **No function or method longer than 80 lines** (from its ``def`` line to its last line, nested
  functions included), except numba kernels: functions decorated with ``njit``, ``jit``,
  ``numba.njit``, ``vectorize``, ``guvectorize`` or raptor's ``compiled`` (:mod:`raptor._jit`),
  with or without arguments, and functions passed by name to ``compiled(...)`` in their module.
* **No module longer than 800 lines.**

Each rule is a helper run on ``src/raptor`` and also tested on small synthetic packages, so a
broken helper cannot pass vacuously.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "raptor"
MAX_FUNCTION_LINES = 80
MAX_MODULE_LINES = 800
#: Decorator names (the last part of a dotted name) that make a function a numba kernel.
KERNEL_DECORATORS = frozenset({"njit", "jit", "vectorize", "guvectorize", "compiled"})


# ----------------------------------------------------------------------------------- helpers


def _modules(root: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every .py file of the package at ``root``."""
    out: dict[str, Path] = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _import_time_imports(body: list[ast.stmt]) -> Iterator[ast.Import | ast.ImportFrom]:
    """The import statements of ``body`` that run when the module is imported."""
    for node in body:
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        elif isinstance(node, ast.If):
            if not _is_type_checking(node.test):
                yield from _import_time_imports(node.body)
            yield from _import_time_imports(node.orelse)
        elif isinstance(node, ast.Try):
            for block in (node.body, node.orelse, node.finalbody):
                yield from _import_time_imports(block)
            for handler in node.handlers:
                yield from _import_time_imports(handler.body)
        elif isinstance(node, ast.With | ast.ClassDef):
            yield from _import_time_imports(node.body)


def import_graph(root: Path) -> dict[str, set[str]]:
    """Module -> the package's modules it imports at import time (see the module docstring)."""
    modules = _modules(root)
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        is_pkg = path.name == "__init__.py"
        package = name if is_pkg else name.rpartition(".")[0]
        for node in _import_time_imports(ast.parse(path.read_text(encoding="utf-8")).body):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            else:
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*anchor, base] if base else anchor)
                targets = [
                    f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base
                    for alias in node.names
                ]
            graph[name].update(t for t in targets if t in modules and t != name)
    return graph


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One shortest cycle ``[a, b, ..., a]`` per strongly connected component with a cycle."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def connect(v: str) -> None:  # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                connect(w)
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
            if len(comp) > 1 or v in graph[v]:
                components.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            connect(v)
    return [_shortest_cycle(graph, comp) for comp in components]


def _shortest_cycle(graph: dict[str, set[str]], comp: list[str]) -> list[str]:
    """The shortest cycle through ``comp[0]`` inside the component (breadth-first)."""
    start, members = comp[0], set(comp)
    parent: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v] & members):
                if w == start:
                    path = [v]
                    while path[-1] != start:
                        path.append(parent[path[-1]])
                    return [*reversed(path), start]
                if w not in parent:
                    parent[w] = v
                    nxt.append(w)
        frontier = nxt
    raise AssertionError(f"no cycle through {start}")  # pragma: no cover - comp has a cycle


@dataclass(frozen=True)
class LongFunction:
    path: Path
    line: int
    name: str
    lines: int

    def __str__(self) -> str:
        return f"{self.path}:{self.line} {self.name} ({self.lines} lines)"


def _decorator_name(node: ast.expr) -> str:
    if isinstance(node, ast.Call):
        node = node.func
    if isinstance(node, ast.Attribute):
        return node.attr
    return node.id if isinstance(node, ast.Name) else ""


def _compiled_by_name(tree: ast.Module) -> set[str]:
    """Names of functions passed to ``compiled(...)`` anywhere in the module."""
    return {
        node.args[0].id
        for node in ast.walk(tree)
        if isinstance(node, ast.Call)
        and _decorator_name(node.func) == "compiled"
        and node.args
        and isinstance(node.args[0], ast.Name)
    }


def long_functions(root: Path, limit: int = MAX_FUNCTION_LINES) -> list[LongFunction]:
    """Functions and methods of the package longer than ``limit`` lines, numba kernels aside
    (paths relative to the package's folder)."""
    out: list[LongFunction] = []
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        kernels = _compiled_by_name(tree)
        for node in ast.walk(tree):
            if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            if node.name in kernels or any(
                _decorator_name(d) in KERNEL_DECORATORS for d in node.decorator_list
            ):
                continue
            n = (node.end_lineno or node.lineno) - node.lineno + 1
            if n > limit:
                out.append(LongFunction(path.relative_to(root.parent), node.lineno, node.name, n))
    return out


def long_modules(root: Path, limit: int = MAX_MODULE_LINES) -> list[tuple[Path, int]]:
    """Modules of the package longer than ``limit`` lines (path relative to the package's
    folder), with their length."""
    out = []
    for path in sorted(root.rglob("*.py")):
        n = len(path.read_text(encoding="utf-8").splitlines())
        if n > limit:
            out.append((path.relative_to(root.parent), n))
    return out


# ----------------------------------------------------------------------------------- raptor


def test_no_import_cycle() -> None:
    cycles = find_cycles(import_graph(SRC))
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_frame_sources_share_a_leaf_module() -> None:
    """Frame, the source base and image decoding live in ``raptor.pipeline.frames``, which
    imports neither frame-source module; the bag source does not import the file sources at all
    (not even lazily)."""
    graph = import_graph(SRC)
    assert not graph["raptor.pipeline.frames"] & {
        "raptor.pipeline.sources", "raptor.pipeline.rosbag"
    }
    tree = ast.parse((SRC / "pipeline" / "rosbag.py").read_text(encoding="utf-8"))
    imported = {
        node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
    } | {a.name for node in ast.walk(tree) if isinstance(node, ast.Import) for a in node.names}
    assert "raptor.pipeline.sources" not in imported
    assert "raptor.pipeline.frames" in graph["raptor.pipeline.rosbag"]


def test_no_long_function() -> None:
    found = long_functions(SRC)
    assert not found, (
        f"functions longer than {MAX_FUNCTION_LINES} lines:\n" + "\n".join(map(str, found))
    )


def test_no_long_module() -> None:
    found = long_modules(SRC)
    assert not found, f"modules longer than {MAX_MODULE_LINES} lines:\n" + "\n".join(
        f"{p} ({n} lines)" for p, n in found
    )


# ----------------------------------------------------------------------------------- helpers


def _package(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "pkg"
    for rel, text in {"__init__.py": "", **files}.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")
    return root


def test_import_graph_finds_a_cycle_and_ignores_lazy_and_type_checking_imports(
    tmp_path: Path,
) -> None:
    root = _package(tmp_path, {
        "a.py": "import os\nfrom pkg import b\n",
        "b.py": "try:\n    from pkg.sub.c import X\nexcept ImportError:\n    X = None\n",
        "sub/__init__.py": "from .c import X\n",
        "sub/c.py": "from ..a import thing\n",
        # d <-> e only through imports that do not run at import time
        "d.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pkg.e import E\n",
        "e.py": "def f():\n    from pkg import d\n\nclass K:\n    def g(self):\n"
                "        import pkg.d\n",
    })
    graph = import_graph(root)
    assert graph["pkg.a"] == {"pkg.b"}
    assert graph["pkg.b"] == {"pkg.sub.c"}
    assert graph["pkg.sub"] == {"pkg.sub.c"}
    assert graph["pkg.sub.c"] == {"pkg.a"}
    assert graph["pkg.d"] == graph["pkg.e"] == set()
    assert find_cycles(graph) == [["pkg.a", "pkg.b", "pkg.sub.c", "pkg.a"]]


def test_import_graph_counts_the_else_branch_of_type_checking(tmp_path: Path) -> None:
    root = _package(tmp_path, {
        "a.py": "if TYPE_CHECKING:\n    pass\nelse:\n    import pkg.b\n",
        "b.py": "class C:\n    import pkg.a\n",
    })
    assert find_cycles(import_graph(root)) == [["pkg.a", "pkg.b", "pkg.a"]]


def test_find_cycles_without_cycles_and_with_a_self_import() -> None:
    assert find_cycles({"a": {"b"}, "b": {"c"}, "c": set()}) == []
    assert find_cycles({"a": {"a"}, "b": set()}) == [["a", "a"]]
    two = find_cycles({"a": {"b"}, "b": {"a"}, "c": {"d"}, "d": {"c"}})
    assert two == [["a", "b", "a"], ["c", "d", "c"]]


def _def(name: str, body_lines: int, decorator: str = "", indent: str = "") -> str:
    head = f"{indent}{decorator}\n" if decorator else ""
    body = "".join(f"{indent}    x{i} = {i}\n" for i in range(body_lines))
    return f"{head}{indent}def {name}():\n{body}"


def test_long_functions_flags_functions_and_methods_but_not_kernels(tmp_path: Path) -> None:
    root = _package(tmp_path, {
        "m.py": (
            "from numba import njit\nimport numba\nfrom raptor._jit import compiled\n\n"
            + _def("exactly_80", 79)
            + _def("too_long", 80)
            + "class C:\n" + _def("method", 85, indent="    ")
            + _def("kernel", 150, "@njit(cache=True)")
            + _def("kernel2", 150, "@numba.njit")
            + _def("kernel3", 150, "@compiled")
            + _def("lazy_kernel", 150)
            + "def get():\n    return compiled(lazy_kernel)\n"
        ),
    })
    found = {(f.name, f.lines) for f in long_functions(root)}
    assert found == {("too_long", 81), ("method", 86)}
    assert all(f.path.name == "m.py" and f.line > 0 for f in long_functions(root))
    assert str(long_functions(root)[0]).startswith("pkg/m.py:")


def test_long_modules(tmp_path: Path) -> None:
    root = _package(tmp_path, {"ok.py": "x = 1\n" * 800, "big.py": "x = 1\n" * 801})
    assert long_modules(root) == [(Path("pkg/big.py"), 801)]


@pytest.mark.parametrize("level, expected", [(1, "pkg.sub.d"), (2, "pkg.d")])
def test_relative_imports_resolve_from_the_package(
    tmp_path: Path, level: int, expected: str
) -> None:
    root = _package(tmp_path, {
        "d.py": "", "sub/__init__.py": "", "sub/d.py": "",
        "sub/m.py": f"from {'.' * level} import d\n",
    })
    assert import_graph(root)["pkg.sub.m"] == {expected}
