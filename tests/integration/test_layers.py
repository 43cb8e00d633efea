"""The package's layering, read from the source: which packages may import which (docs/DESIGN.md, "Layers"), and
no import cycle between modules.

For the layers every ``import`` counts, also those inside functions: a lazy import of a higher layer is a cycle all
the same. For the modules the imports run when a module is imported count (not those inside functions or under
``if TYPE_CHECKING:``): a cycle among them leaves a module half-initialised, depending on which is imported first.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO

ROOT = REPO / "semavoid"

# Bottom to top. A package may import its own modules and packages of lower layers only; packages that share a
# layer are independent of each other.
LAYERS: list[set[str]] = [
    {"errors"},
    {"utils", "_torchvision", "identity"},
    {"config", "io", "registry"},
    {"keypoints", "refine", "losses", "viz"},
    {"metrics"},
    {"masks"},
    {"data"},
    {"detectors"},
    {"distill"},
    {"callbacks"},
    {"features"},
    {"eval", "inference"},
    {"privacy"},
    {"maps"},
    {"pipelines"},
    {"cli"},
]
LEVEL = {name: i for i, layer in enumerate(LAYERS) for name in layer}


def _unit(module: str) -> str:
    """``semavoid.eval.core.cache`` -> ``eval``; a top-level module (``semavoid.losses``) is its own unit."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _imported(node: ast.Import | ast.ImportFrom, package: list[str]) -> list[tuple[str, list[str]]]:
    """What one import statement of a module of ``package`` names: ``(module, names taken from it)`` pairs, relative
    imports resolved (``import a.b`` -> ``("a.b", [])``; ``from .m import x, y`` -> ``("<package>.m", ["x", "y"])``)."""
    if isinstance(node, ast.Import):
        return [(a.name, []) for a in node.names]
    base = package[: len(package) - node.level + 1] if node.level else []
    return [(".".join(base + ([node.module] if node.module else [])), [a.name for a in node.names])]


def _imports(path: Path) -> set[str]:
    """The ``semavoid.*`` modules a source file imports (relative imports resolved)."""
    rel = path.relative_to(ROOT.parent).with_suffix("")
    package = list(rel.parts[:-1])  # a module's package; for an __init__ the package itself
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import | ast.ImportFrom):
            for mod, names in _imported(node, package):
                bare = isinstance(node, ast.ImportFrom) and not node.module  # from .. import x: x is the module
                found |= {f"{mod}.{n}" for n in names} if bare else {mod}
    return {m for m in found if m.startswith("semavoid.")}


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _import_time_imports(tree: ast.Module) -> list[ast.Import | ast.ImportFrom]:
    """The import statements that run when the module is imported: at module level, in classes, ``try``, ``with``
    and ``if`` blocks; not in functions, nor under ``if TYPE_CHECKING:`` (its ``else`` runs)."""
    found, todo = [], list(tree.body)
    while todo:
        node = todo.pop()
        if isinstance(node, ast.Import | ast.ImportFrom):
            found.append(node)
        elif isinstance(node, ast.If) and _is_type_checking(node.test):
            todo += node.orelse
        elif not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
            todo += ast.iter_child_nodes(node)
    return found


def _module_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """Module -> the modules of the package at ``root`` that importing it runs (a package is its ``__init__``).

    ``from m import x`` runs ``m``'s packages and ``m``, then the submodule ``m.x`` if ``x`` is one; the importer's
    own packages already run before it, so they count only for names taken from their code."""
    names = {}
    for path in root.rglob("*.py"):
        rel = path.relative_to(root.parent).with_suffix("")
        names[path] = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
    modules = set(names.values())

    def prefixes(dotted: str) -> set[str]:
        parts = dotted.split(".")
        return {".".join(parts[:i]) for i in range(1, len(parts))}

    graph = {}
    for path, name in names.items():
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        running = prefixes(name) | {name}
        targets: set[str] = set()
        for node in _import_time_imports(ast.parse(path.read_text())):
            for mod, taken in _imported(node, package):
                subs = {f"{mod}.{n}" for n in taken} & modules
                names_of_mod = len(subs) < len(taken)  # names its code defines: that code must have run
                targets |= (prefixes(mod) - running) | subs | ({mod} if names_of_mod or mod not in running else set())
        graph[name] = (targets & modules) - {name}
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the directed ``graph`` as the path ``[a, b, ..., a]``, or None if it has none."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(node: str, path: list[str]) -> list[str] | None:
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt]
            if nxt not in state and (cycle := visit(nxt, path + [nxt])):
                return cycle
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state and (cycle := visit(start, [start])):
            return cycle
    return None


def _graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT)
        src = rel.parts[0].removesuffix(".py") if rel.parts else ""
        if src == "__init__":  # the package's lazy facade re-exports every layer by name
            continue
        graph.setdefault(src, set()).update(_unit(m) for m in _imports(path))
    return {k: {u for u in v if u and u != k} for k, v in graph.items()}


def test_every_package_has_a_layer():
    assert set(_graph()) - {"conf", "assets"} <= set(LEVEL), sorted(set(_graph()) - set(LEVEL))


def test_imports_point_down_the_layers_only():
    graph = _graph()
    bad = [
        f"{src} -> {dst}"
        for src, dsts in sorted(graph.items())
        for dst in sorted(dsts)
        if src in LEVEL and dst in LEVEL and LEVEL[dst] >= LEVEL[src]
    ]
    assert not bad, f"imports against the layering: {bad}"


def test_there_is_no_package_level_import_cycle():
    assert _cycle(_graph()) is None, " -> ".join(_cycle(_graph()) or [])


def test_there_is_no_module_level_import_cycle():
    cycle = _cycle(_module_graph())
    assert cycle is None, "modules importing each other at import time: " + " -> ".join(cycle or [])


def test_the_module_check_catches_a_cycle(tmp_path):
    """Two modules importing each other form a cycle; an import inside a function or under ``TYPE_CHECKING`` does
    not, and neither does a package importing its own modules."""
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    files = {
        "__init__.py": "from .a import A\nfrom . import sub\n",
        "a.py": "from .b import B\nA = 1\n",
        "b.py": "B = 2\ndef f():\n    from .a import A\n",
        "sub/__init__.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from ..a import A\n",
        "sub/c.py": "import pkg.sub\n",
        "d.py": "from pkg.sub import c\n",
    }
    for name, text in files.items():
        (pkg / name).write_text(text)
    graph = _module_graph(pkg)
    assert graph == {"pkg": {"pkg.a", "pkg.sub"}, "pkg.a": {"pkg.b"}, "pkg.b": set(), "pkg.sub": set(),
                     "pkg.sub.c": set(),
                     "pkg.d": {"pkg.sub", "pkg.sub.c"}}  # fmt: skip
    assert _cycle(graph) is None
    (pkg / "b.py").write_text("from . import a\nB = 2\n")
    assert _cycle(_module_graph(pkg)) == ["pkg.a", "pkg.b", "pkg.a"]
    (pkg / "b.py").write_text("class B:\n    try:\n        from .a import A\n    except ImportError:\n        pass\n")
    assert _cycle(_module_graph(pkg)) == ["pkg.a", "pkg.b", "pkg.a"]  # a class body runs at import time


def test_the_graph_is_read_correctly():
    """The reader sees relative, absolute and in-function imports (else the tests above could not fail)."""
    graph = _graph()
    assert "io" in graph["detectors"]  # from ..io.weights import ...
    assert "eval" in graph["privacy"]  # the plug-in registers with the evaluation registry
    assert "masks" in graph["data"]


def test_import_semavoid_is_light_and_imports_no_cli():
    code = (
        "import sys, semavoid; "
        "heavy = [m for m in sys.modules if m.split('.')[0] in ('torch', 'lightning', 'hydra', 'cv2', 'kornia')]; "
        "cli = [m for m in sys.modules if m.startswith('semavoid.cli')]; "
        "print(len(heavy), len(cli), 'torchvision' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["0", "0", "False"]


@pytest.mark.slow
def test_public_names_resolve_without_the_cli():
    code = (
        "import sys, semavoid; [getattr(semavoid, n) for n in semavoid.__all__]; "
        "print(sorted(m for m in sys.modules if m.startswith('semavoid.cli')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]"
