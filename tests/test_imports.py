"""No import circle in the package (docs/architecture.md, "Imports"), counting the imports
inside functions: a circle hidden in a function still ties two modules into one.

The graph is read from the source with ``ast``, walking whatever modules the tree holds, so a
new layout needs no change here. An edge ``a -> b`` is an ``import b`` / ``from b import ...``
anywhere in ``a`` (top level, functions, ``TYPE_CHECKING`` blocks) or an
``importlib.import_module("b")`` with a literal name; ``from pkg import name`` points at the
submodule ``pkg.name`` when there is one, else at ``pkg`` itself (its ``__init__``). A package's
own ``__init__`` is not an implicit edge: Python imports a parent before its child, which is no
circle.
"""
from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "aif_controller"


def module_files(root: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` under the package directory ``root``."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _resolve(module: str, is_package: bool, level: int, name: str | None) -> str:
    """The absolute name of ``from <level dots><name> import ...`` written in ``module``."""
    if level == 0:
        return name or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[:len(base) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def import_graph(root: Path = PACKAGE) -> dict[str, set[str]]:
    """Module -> the package's modules it imports (see the module docstring)."""
    files = module_files(root)
    graph: dict[str, set[str]] = {name: set() for name in files}
    for module, path in files.items():
        is_package = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(module, is_package, node.level, node.module)
                for alias in node.names:
                    sub = f"{base}.{alias.name}"
                    targets.append(sub if sub in files else base)
            elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                  and node.func.attr == "import_module" and node.args
                  and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
                targets = [node.args[0].value]
            graph[module] |= {t for t in targets if t in files and t != module}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(graph) + 100))

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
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


def test_the_package_has_no_import_circle():
    graph = import_graph()
    assert len(graph) > 20  # the walk found the package
    assert cycles(graph) == []


def _write(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root / "pkg"


@pytest.mark.parametrize("b_text", [
    "def f():\n    from .a import x\n",  # a circle hidden inside a function
    "from . import a\n",  # through the parent's name of a submodule
    "import importlib\nimportlib.import_module('pkg.sub.a')\n",
    "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .a import x\n",
])
def test_a_circle_is_found_however_it_is_written(tmp_path, b_text):
    root = _write(tmp_path, {"pkg/__init__.py": "", "pkg/sub/__init__.py": "",
                             "pkg/sub/a.py": "from .b import y\nx = 1\n", "pkg/sub/b.py": b_text,
                             "pkg/c.py": "from .sub import a\n"})
    assert cycles(import_graph(root)) == [["pkg.sub.a", "pkg.sub.b"]]


def test_a_package_importing_its_submodules_is_no_circle(tmp_path):
    root = _write(tmp_path, {"pkg/__init__.py": "", "pkg/k/__init__.py": "from .a import f\n",
                             "pkg/k/a.py": "from .b import g\n", "pkg/k/b.py": "import math\n",
                             "pkg/m.py": "from .k import f\nfrom ..pkg.k import b\n"})
    graph = import_graph(root)
    assert graph["pkg.k"] == {"pkg.k.a"} and graph["pkg.m"] == {"pkg.k", "pkg.k.b"}
    assert cycles(graph) == []
