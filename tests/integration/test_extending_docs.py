"""docs/extending.md works as written: its files make a plug-in package, installed the way pip records one, and its
other Python blocks run in order, in one namespace, in a fresh interpreter (so the page cannot drift from the code).

A fenced block whose first line is ``# <relative path>`` is that file; every other ```python block is run.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from tests.conftest import REPO

DOC = REPO / "docs" / "extending.md"
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
FILE_HEADER = re.compile(r"# ([\w./-]+\.(?:py|yaml|toml))\n")
KINDS = ("semavoid.detectors", "semavoid.masks", "semavoid.features", "semavoid.benchmarks")

RUNNER = """
import json, sys
namespace = {"__name__": "__main__"}
for i, code in enumerate(json.load(open(sys.argv[1])), 1):
    exec(compile(code, f"docs/extending.md, run block {i}", "exec"), namespace)
"""


def page() -> tuple[dict[str, str], list[str]]:
    """``({path: content} of the page's files, [code of the Python blocks to run, in order])``."""
    files, blocks = {}, []
    for lang, body in FENCE.findall(DOC.read_text()):
        header = FILE_HEADER.match(body)
        if header:
            files[header.group(1)] = body[header.end() :]
        elif lang == "python":
            blocks.append(body)
    return files, blocks


def install(root: Path, files: dict[str, str]) -> None:
    """Write the files under ``root`` (each folder of a module a package) and the ``.dist-info`` that
    ``pip install -e .`` records for the page's ``pyproject.toml``, so its entry points are found on ``sys.path``."""
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    for module in root.glob("my_plugins/**/*.py"):
        for folder in module.relative_to(root).parents[:-1]:
            (root / folder / "__init__.py").touch()
    project = tomllib.loads(files["pyproject.toml"])["project"]
    info = root / f"{project['name'].replace('-', '_')}-{project['version']}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {project['name']}\nVersion: {project['version']}\n")
    groups = project["entry-points"]
    (info / "entry_points.txt").write_text(
        "".join(f"[{g}]\n" + "".join(f"{k} = {v}\n" for k, v in eps.items()) + "\n" for g, eps in groups.items())
    )


def test_the_page_shows_each_kind_in_one_file():
    files, blocks = page()
    groups = tomllib.loads(files["pyproject.toml"])["project"]["entry-points"]
    assert set(KINDS) <= set(groups), "a detector, a mask source, a feature method and a benchmark"
    for group in KINDS:
        for target in groups[group].values():
            module = target.split(":")[0]
            assert f"{module.replace('.', '/')}.py" in files, f"{group}: {target} is not a file of the page"
    assert len(blocks) >= 4


@pytest.mark.slow
def test_the_page_runs_as_written(tmp_path):
    files, blocks = page()
    install(tmp_path, files)
    (tmp_path / "blocks.json").write_text(json.dumps(blocks))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), str(REPO), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run(
        [sys.executable, "-c", RUNNER, "blocks.json"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert (tmp_path / "runs/my_detector/student.pt").is_file()
    for run in ("avoidance", "noise", "noise_sn"):
        assert (tmp_path / "runs" / run / "results.json").is_file()
