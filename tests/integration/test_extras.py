"""Optional dependencies: each is installed by a declared extra, and a missing one fails at start-up with one line
naming that extra (not after a training)."""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from semavoid.cli.train import require_extras
from semavoid.errors import MissingResourceError
from semavoid.utils import OPTIONAL, require
from tests.conftest import REPO, compose_config


def _extras() -> dict[str, set[str]]:
    """Each extra of pyproject.toml -> the distributions it installs (names without version bounds)."""
    table = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    return {extra: {re.split(r"[<>=!~\[; ]", req, maxsplit=1)[0] for req in reqs} for extra, reqs in table.items()}


def test_every_optional_package_is_in_the_extra_its_error_names():
    extras = _extras()
    for module, (dist, extra) in OPTIONAL.items():
        assert dist in extras.get(extra, set()), f"{module}: {dist} is not in the extra [{extra}]"
    assert set(extras) - {"dev"} == {extra for _, extra in OPTIONAL.values()}  # no extra without its check


def test_a_missing_package_is_one_line_naming_its_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pycolmap", None)  # None in sys.modules: the import fails
    with pytest.raises(MissingResourceError, match=r'^semavoid-map needs pycolmap: pip install "semavoid\[maps\]"$'):
        require("pycolmap", "semavoid-map")
    for name in ("skimage", "skimage.data"):  # an earlier import leaves the submodule in sys.modules
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(MissingResourceError, match=r'scikit-image: pip install "semavoid\[matching\]"'):
        require("skimage.data", "the photos")  # a submodule is looked up by its package


def test_the_training_run_checks_its_extras_before_training(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "skimage", None)
    monkeypatch.setitem(sys.modules, "skimage.data", None)
    require_extras(compose_config(["+recipe=demo"], str(tmp_path)))  # no summary.matching: nothing to check
    with pytest.raises(MissingResourceError, match=r'pip install "semavoid\[matching\]"'):
        require_extras(compose_config(["+recipe=demo_shared"], str(tmp_path)))


@pytest.mark.slow
def test_demo_shared_without_scikit_image_fails_at_start_up(tmp_path):
    hidden = tmp_path / "hidden" / "skimage"
    hidden.mkdir(parents=True)
    (hidden / "__init__.py").write_text('raise ImportError("scikit-image is hidden")\n')
    env = {**os.environ, "PYTHONPATH": str(hidden.parent), "HYDRA_FULL_ERROR": "0"}
    res = subprocess.run(["semavoid", "+recipe=demo_shared", f"hydra.run.dir={tmp_path / 'run'}"], cwd=tmp_path,
                         capture_output=True, text=True, env=env, timeout=300)  # fmt: skip
    assert res.returncode == 2 and res.stderr == (
        "semavoid: error: summary.matching (the matching figures of recipe=demo_shared) needs scikit-image: "
        'pip install "semavoid[matching]"\n'
    )
    assert not (tmp_path / "run" / "checkpoints").exists()  # nothing was trained


def _hide(monkeypatch, *names: str) -> None:
    for name in names:  # None in sys.modules: the import fails, as if the package were not installed
        monkeypatch.setitem(sys.modules, name, None)


def test_each_optional_import_names_its_extra(monkeypatch, tmp_path):
    from semavoid.eval.summary.matching_check import skimage_photo
    from semavoid.maps.colmap import require_pycolmap
    from semavoid.masks.yolo import load_yolo
    from semavoid.privacy.probes import check_probes

    _hide(monkeypatch, "ultralytics", "pycolmap", "skimage", "skimage.data")
    seg = r'needs ultralytics: pip install "semavoid\[seg\]"$'
    with pytest.raises(MissingResourceError, match=r"^backend=ultralytics \(the YOLO masks\) " + seg):
        load_yolo("yolov8n-seg.yaml", "segment")
    with pytest.raises(MissingResourceError, match=r"^the yolo probe " + seg):
        check_probes(["yolo"], "yolov8x.pt")
    with pytest.raises(MissingResourceError, match=r'needs pycolmap: pip install "semavoid\[maps\]"$'):
        require_pycolmap()
    with pytest.raises(MissingResourceError, match=r'needs scikit-image: pip install "semavoid\[matching\]"$'):
        skimage_photo("camera")

    from semavoid.privacy.prw import _loadmat
    from semavoid.privacy.synthetic_prw import write_synthetic_prw

    _hide(monkeypatch, "scipy", "scipy.io")
    prw = r'needs scipy: pip install "semavoid\[prw\]"$'
    with pytest.raises(MissingResourceError, match=r"^reading PRW's .mat annotations " + prw):
        _loadmat(Path("frame_test.mat"))
    with pytest.raises(MissingResourceError, match=r"^the synthetic PRW set " + prw):
        write_synthetic_prw(tmp_path / "prw")
    assert not (tmp_path / "prw").exists()  # refused before anything is written


def test_no_optional_package_is_imported_around_require():
    """Every import of an optional package in semavoid/ goes through :func:`require` (or is for type checking only)."""

    def optional(name: str | None) -> bool:
        return bool(name) and any(name == k or name.startswith(f"{k}.") for k in OPTIONAL)

    offenders = []
    for path in sorted((REPO / "semavoid").rglob("*.py")):
        tree = ast.parse(path.read_text())
        typing_only = {
            id(n)
            for node in ast.walk(tree)
            if isinstance(node, ast.If) and ast.unparse(node.test) == "TYPE_CHECKING"
            for n in ast.walk(node)
        }
        for node in ast.walk(tree):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            names += [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 else []
            if id(node) not in typing_only and any(optional(n) for n in names):
                offenders.append(f"{path.relative_to(REPO)}:{node.lineno}: {ast.unparse(node)}")
    assert not offenders
