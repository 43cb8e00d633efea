"""The notebooks run top to bottom on the CPU (nbclient), are stored without outputs, and hold no machine paths."""

from __future__ import annotations

import json
import re
import time

import pytest

from tests.conftest import REPO

NOTEBOOKS = sorted((REPO / "notebooks").glob("*.ipynb"))


def test_the_four_notebooks_exist():
    assert [p.stem for p in NOTEBOOKS] == ["01_quickstart", "02_custom_detector_and_classes", "03_evaluate", "04_maps"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_is_clean_and_portable(path):
    nb = json.loads(path.read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert all(not c.get("outputs") and c.get("execution_count") is None for c in code), "strip the outputs"
    source = "".join("".join(c["source"]) for c in nb["cells"])
    assert not re.search(r"(/work/|/home/|/root/|/tmp/|C:\\\\)", source), "no paths of a particular machine"
    # the public API is the top-level package: `import semavoid` and `semavoid.<name in __all__>`
    assert not re.findall(r"^\s*from semavoid|^\s*import semavoid\.", source, re.M), "import semavoid only"
    import semavoid

    used = set(re.findall(r"\bsemavoid\.(\w+)", source)) - {"conf"}  # semavoid.conf: the Hydra config module
    assert used <= set(semavoid.__all__), f"not public: {sorted(used - set(semavoid.__all__))}"


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_top_to_bottom(path, tmp_path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=240, kernel_name="python3", resources={"metadata": {"path": tmp_path}})
    start = time.monotonic()
    client.execute()
    elapsed = time.monotonic() - start
    assert elapsed < 180, f"{path.name} took {elapsed:.0f} s (budget: 3 min on the CPU)"
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors
