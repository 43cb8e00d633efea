"""Training imports only what it runs: the benchmarks of ``semavoid-eval``, LightGlue, the robust-estimator
packages, the privacy and SfM plug-ins and the paper tables load when a run asks for them, not with ``semavoid``'s
training entry point (``summary.matching`` imports the HPatches benchmark when it runs)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

# modules a training run does not use unless its config names them (not kornia.feature.lightglue: ``import kornia``
# loads it, and the detectors need kornia)
NOT_FOR_TRAINING = (
    "semavoid.pipelines.evaluate",
    "semavoid.eval.avoidance.benchmark",
    "semavoid.eval.hpatches.benchmark",
    "semavoid.eval.relpose.benchmark",
    "semavoid.eval.hpatches.synthetic",
    "semavoid.eval.hpatches.sequences",
    "semavoid.eval.relpose.pairs",
    "semavoid.eval.relpose.trajectory",
    "semavoid.eval.matching.lightglue",
    "semavoid.eval.geometry",
    "semavoid.eval.paper.tables",
    "semavoid.eval.paper.report",
    "semavoid.eval.footage",
    "pycolmap",
    "poselib",
)
# whole packages: no module of theirs may load
NOT_FOR_TRAINING_PACKAGES = ("semavoid.privacy", "semavoid.maps")


def _loaded_after_import(module: str) -> list[str]:
    """The modules of :data:`NOT_FOR_TRAINING` (and of the packages) in ``sys.modules`` after a fresh interpreter
    imports ``module``."""
    code = (
        f"import json, sys, {module}; "
        f"names = {list(NOT_FOR_TRAINING)!r}; packages = {NOT_FOR_TRAINING_PACKAGES!r}; "
        "print(json.dumps(sorted(m for m in sys.modules if m in names or m.startswith(packages))))"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


@pytest.mark.slow
@pytest.mark.parametrize("module", ["semavoid.pipelines.train", "semavoid.cli.train"])
def test_training_entry_point_loads_no_benchmark(module):
    assert _loaded_after_import(module) == []


@pytest.mark.slow
def test_the_pipelines_names_are_the_functions_however_imported():
    """``semavoid.pipelines`` loads each pipeline on first use, and ``train``/``evaluate`` stay the functions after
    their modules were imported directly (which sets a submodule as its package's attribute)."""
    code = (
        "import sys, semavoid, semavoid.pipelines.train, semavoid.pipelines.evaluate; "
        "from semavoid import pipelines; from semavoid.pipelines import evaluate, train; "
        "print(all(callable(f) and f.__module__ == 'semavoid.pipelines.' + f.__name__ for f in "
        "(train, evaluate, pipelines.train, pipelines.evaluate, semavoid.train, semavoid.evaluate)))"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and res.stdout.split() == ["True"], res.stderr[-2000:]


@pytest.mark.slow
def test_benchmarks_register_on_first_lookup():
    """The built-in benchmarks and matchers are still there for whoever asks (``semavoid-eval``), by name or by
    listing the registry."""
    code = (
        "import sys; from semavoid.eval.core.registry import BENCHMARKS, get_benchmark; "
        "from semavoid.eval.matching.matchers import MATCHERS; "
        "assert 'semavoid.eval.hpatches.benchmark' not in sys.modules; "
        "print(get_benchmark('relpose').name, {'avoidance', 'hpatches'} <= set(BENCHMARKS), sorted(MATCHERS))"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.split("\n")[0] == "relpose True ['lightglue', 'mnn']"
