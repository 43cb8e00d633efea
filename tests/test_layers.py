"""The package's layering, read from the source: which packages may import which (docs/DESIGN.md, "Layers").

Every ``import`` counts, also those inside functions: a lazy import of a higher layer is a cycle all the same.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "semavoid"

# Bottom to top. A package may import its own modules and packages of lower layers only; packages that share a
# layer are independent of each other.
LAYERS: list[set[str]] = [
    {"errors"},
    {"utils", "_torchvision", "schemas", "identity"},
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
    """``semavoid.eval.cache`` -> ``eval``; a top-level module (``semavoid.losses``) is its own unit."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _imports(path: Path) -> set[str]:
    """The ``semavoid.*`` modules a source file imports (relative imports resolved)."""
    rel = path.relative_to(ROOT.parent).with_suffix("")
    package = list(rel.parts[:-1])  # a module's package; for an __init__ the package itself
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("semavoid.")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
                targets = [mod] if node.module else [f"{mod}.{a.name}" for a in node.names]
            else:
                targets = [node.module or ""]
            found |= {t for t in targets if t.startswith("semavoid.")}
    return found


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
    graph = _graph()
    state: dict[str, int] = {}

    def visit(node: str, path: list[str]) -> list[str] | None:
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path + [nxt]
            if nxt not in state and (cycle := visit(nxt, path + [nxt])):
                return cycle
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state:
            assert visit(start, [start]) is None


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


def test_public_names_resolve_without_the_cli():
    code = (
        "import sys, semavoid; [getattr(semavoid, n) for n in semavoid.__all__]; "
        "print(sorted(m for m in sys.modules if m.startswith('semavoid.cli')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]"
