"""The paper's tables: its numbers copied exactly, and each printed in the paper's layout beside semavoid's results."""

from __future__ import annotations

import json
import re
import subprocess
import tomllib
from pathlib import Path

import numpy as np
import pytest

from semavoid.cli.common import options
from semavoid.cli.paper_table import PaperTableConfig, print_table
from semavoid.errors import ConfigError, MissingResourceError, SemavoidError
from semavoid.eval.core.cache import FeatureCache
from semavoid.eval.core.registry import get_benchmark
from semavoid.eval.core.report import write_result
from semavoid.eval.paper.report import average_rank, paper_table, read_results
from semavoid.eval.paper.tables import (
    IMC_SCENES,
    PAPER_TABLES,
    TABLE1_YOLO,
    TABLE2_REID,
    TABLE3_HPATCHES,
    TABLE4_IMC,
    TABLE5_WILDSLAM,
)
from semavoid.eval.relpose.benchmark import RelPoseConfig, run_relpose
from tests.conftest import REPO, SHARED, compose_command, compose_eval
from tests.fixtures.eval import write_hpatches
from tests.unit.eval.test_relpose import StubExtractor, scene
from tests.unit.eval.test_relpose_groups import write_imc_scene, write_tum_sequence

# the paper's LaTeX source ships in the project's shared folder beside the checkout (../shared/seeds)
PAPER = SHARED / "seeds" / "misanthrope-paper.tex"


def _paper_rows(label: str) -> dict[str, list[float | None]]:
    """``{first cell: numbers}`` of the rows of the paper's table ``label`` (LaTeX markup stripped)."""
    tex = PAPER.read_text()
    body = next(b for b in re.split(r"\\begin\{table", tex) if f"\\label{{{label}}}" in b)
    rows = {}
    for line in body.splitlines():
        line = line.replace(r"\text{Misanthrope}_s", "Misanthrope_s")
        line = re.sub(r"~?\\cite\{[^}]*\}|\\(textbf|underline)|\\%|[{}$\\]", "", line)
        cells = [c.strip() for c in line.rstrip().removesuffix("\\").split("&")]
        if len(cells) > 2 and re.fullmatch(r"[\d.]+", cells[1]):
            rows[cells[0]] = [None if c == "-" else float(c) for c in cells[1:]]
    return rows


@pytest.mark.skipif(not PAPER.is_file(), reason="the paper's source is not on this machine")
def test_the_numbers_are_the_papers():
    assert _paper_rows("tab:HPatches") == {m: list(v) for m, v in TABLE3_HPATCHES.items()}
    assert _paper_rows("tab:maa_10") == {m: list(v) for m, v in TABLE4_IMC.items()}
    assert _paper_rows("tab:wild_results") == {m: list(v) for m, v in TABLE5_WILDSLAM.items()}
    yolo = _paper_rows("tab:person_detection_results")
    assert yolo == {metric: list(cols.values()) for metric, cols in TABLE1_YOLO.items()}
    reid = _paper_rows("tab:person_reid_results_both")
    order = ("GT LKT", "GT HKT", "YOLO LKT", "YOLO HKT")
    assert reid == {m: [v for g in order for v in groups[g]] for m, groups in TABLE2_REID.items()}


def test_average_rank_reproduces_the_papers_column():
    ranked = {m: v[:9] for m, v in TABLE4_IMC.items() if v[-1] is not None}
    assert {m: round(r, 2) for m, r in average_rank(ranked).items()} == {
        m: v[-1] for m, v in TABLE4_IMC.items() if v[-1]
    }
    assert average_rank({"a": [1.0, np.nan], "b": [0.5, 2.0]}) == {"a": 1.0, "b": 1.5}


def _write(folder: Path, results: dict) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "comparison.json").write_text(json.dumps(results))
    return folder


def _row(text: str, label: str) -> str:
    return next(line for line in text.splitlines() if line.startswith(f"| {label} |"))


def test_hpatches_table_from_a_semavoid_eval_run(tmp_path):
    from semavoid.pipelines.evaluate import evaluate

    write_hpatches(tmp_path / "hp")
    over = ["+benchmark=hpatches", f"benchmark.root={tmp_path / 'hp'}", "compare=[sift]", "benchmark.max_keypoints=500"]
    sift = evaluate(compose_eval(over, str(tmp_path / "out")))["SIFT"]
    text = paper_table("table3", read_results(tmp_path / "out"), {"DeDoDe": "SIFT"})
    assert text.startswith("### Table 3: HPatches [%]")
    assert "| Method | MMA 1px paper | MMA 1px semavoid | MMA 3px paper |" in text
    ours = [f"{100 * sift[k]:.2f}" for k in ("mma@1", "mma@3", "mma@5", "mha@1", "mha@3", "mha@5")]
    paper = ["33.49", "73.69", "83.24", "56.90", "83.97", "90.00"]
    assert _row(text, "DeDoDe") == "| DeDoDe | " + " | ".join(f"{p} | {o}" for p, o in zip(paper, ours)) + " |"
    assert _row(text, "XFeat") == "| XFeat | 19.89 | – | 56.56 | – | 71.13 | – | 47.07 | – | 81.72 | – | 89.83 | – |"
    assert "No semavoid result for: ALIKED, DISK, SuperPoint, XFeat, Misanthrope, Misanthrope_s" in text


def table(*overrides: str) -> str:
    """``semavoid-paper-table OVERRIDES`` in this process: the config composed as the command does, then run."""
    return print_table(options(compose_command("paper_table", list(overrides)), PaperTableConfig, "table=..."))


def _relpose_run(tmp_path: Path, label: str, conf: RelPoseConfig, cam_of: dict | None = None) -> Path:
    """The output folder of a real relpose run for ``label`` (stub features, ``write_result`` as semavoid-eval)."""
    X, cams = scene(4)
    res = run_relpose(FeatureCache(None, StubExtractor(X, cams, cam_of=cam_of)), conf, tmp_path / label)
    write_result(tmp_path / label, get_benchmark("relpose"), label, res)
    return tmp_path / label


def test_imc_and_wildslam_tables_from_relpose_runs(tmp_path, capsys):
    _, cams = scene(4)
    write_imc_scene(tmp_path / "imc", "british_museum", cams, [0, 1, 2])
    run = _relpose_run(tmp_path, "Misanthrope", RelPoseConfig(root=str(tmp_path / "imc"), imc_pairs="all"))
    dedode = _write(tmp_path / "dedode", {"DeDoDe": {"benchmark": "relpose", "acc@10/british_museum": 0.5}})
    table("table=imc", f"results=[{run},{dedode}]")
    text = capsys.readouterr().out
    assert _row(text, "Misanthrope").startswith("| Misanthrope | 83.25 | 100.00 | 78.08 | – |")
    assert _row(text, "Misanthrope").endswith("| 1.89 | 1.00 |")  # ranked first on the scene present
    assert _row(text, "DeDoDe").startswith("| DeDoDe | 82.36 | 50.00 |") and _row(text, "DeDoDe").endswith("| 2.00 |")
    assert "1 british_museum, 2 florence_cathedral_side" in text and len(IMC_SCENES) == 9
    cam_of = write_tum_sequence(tmp_path / "crowd", cams, [0, 1, 2, 3], wrong=3)
    conf = RelPoseConfig(format="trajectory", root=str(tmp_path / "crowd" / "rgb"), intrinsics=[500, 500, 320, 240],
                         trajectory=str(tmp_path / "crowd" / "groundtruth.txt"), gap=1, min_baseline=0.0)  # fmt: skip
    run = _relpose_run(tmp_path, "misanthrope", conf, cam_of)
    flat = json.loads((run / "results.json").read_text())
    table("table=table5", f"results={run}", f"output={tmp_path / 't5.md'}")
    text = capsys.readouterr().out
    acc = "39.94 | 66.67 | 87.21 | 66.67 | 91.45 | 66.67"  # 2 of the 3 pairs right: the last frame's pose is off
    assert _row(text, "Misanthrope") == f"| Misanthrope | 0.42 | {flat['mre']:.2f} | 1.21 | {flat['mte']:.2f} | {acc} |"
    assert (tmp_path / "t5.md").read_text() == text


def test_privacy_and_avoidance_tables(tmp_path, capsys):
    # the privacy keys as the privacy benchmark writes them (pinned in test_reid.py / test_segnet_yolo.py)
    priv = {
        "DeDoDe": {"benchmark": "privacy", "yolo_precision_original@lkt": 0.6, "yolo_precision_inversion@lkt": 0.4,
                   "reid_gt_rank1_original@lkt": 61.0, "reid_gt_rank1_inversion@lkt": 30.0},
        "Misanthrope": {"benchmark": "privacy", "yolo_precision_inversion@lkt": 0.1, "yolo_recall_inversion@hkt": 0.5,
                        "reid_yolo_rank10_inversion@hkt": 20.0},
        "DeDoDe+SN": {"benchmark": "privacy", "reid_gt_rank5_inversion@hkt": 9.0},
    }  # fmt: skip
    folder = _write(tmp_path / "priv", priv)
    table("table=yolo", f"results={folder}")
    text = capsys.readouterr().out
    assert (
        _row(text, "Precision")
        == "| Precision | 59.75 | 60.00 | 47.98 | 40.00 | 8.86 | 10.00 | 57.98 | – | 47.28 | – |"
    )
    assert _row(text, "Recall").endswith("| 58.68 | 50.00 |")
    table("table=table2", f"results={folder}")
    gt, yolo = capsys.readouterr().out.split("YOLO bounding boxes")
    assert _row(gt, "Original").startswith("| Original | 61.89 | 61.00 |")
    assert _row(gt, "DeDoDe").startswith("| DeDoDe | 28.25 | 30.00 |")
    assert "| 5.35 | – | 9.58 | 9.00 |" in _row(gt, "DeDoDe+SN")
    assert _row(yolo, "Misanthrope").endswith("| 24.02 | 20.00 |")
    avoid = {"DeDoDe": {"benchmark": "avoidance", "on_mask@1000": 0.151},
             "Misanthrope": {"benchmark": "avoidance", "on_mask@1000": 0.025, "count_on_mask@1000": 25.0}}  # fmt: skip
    table("table=fig2", f"results={_write(tmp_path / 'avoid', avoid)}")
    text = capsys.readouterr().out
    assert (
        _row(text, "1000") == "| 1000 | > 5x Misanthrope | 15.10 | 2-3 | 2.50 | above Misanthrope | – | ~30 | 25.00 |"
    )


def test_an_oracle_sn_row_is_never_the_papers_without_saying_so():
    oracle = {"DeDoDe": {"benchmark": "privacy", "reid_gt_rank1_inversion@lkt": 30.0},
              "DeDoDe+SN(oracle)": {"benchmark": "privacy", "reid_gt_rank1_inversion@lkt": 2.0}}  # fmt: skip
    text = paper_table("table2", oracle)  # not matched to the paper's DeDoDe+SN by its name
    assert "No semavoid result for: Misanthrope, DeDoDe+SN" in text and "paper's table: DeDoDe+SN(oracle)." in text
    text = paper_table("table2", oracle, {"DeDoDe+SN": "DeDoDe+SN(oracle)"})  # matched by hand: noted
    note = "Oracle rows, +SN on the ground-truth masks and not the paper's YOLOv8-seg: DeDoDe+SN = DeDoDe+SN(oracle)."
    assert "| 2.00 |" in _row(text, "DeDoDe+SN") and note in text
    yolo_sn = {"DeDoDe": oracle["DeDoDe"], "DeDoDe+SN": oracle["DeDoDe+SN(oracle)"]}  # semantic_filter=paper's label
    text = paper_table("table2", yolo_sn)
    assert "Oracle rows" not in text and "| 2.00 |" in _row(text, "DeDoDe+SN")


def test_errors_name_what_is_wrong(tmp_path):
    folder = _write(tmp_path / "hp", {"SIFT": {"benchmark": "hpatches", "mma@1": 0.5}})
    for overrides, message in [
        (["table=table9", f"results={folder}"], "unknown table 'table9'"),
        (
            ["table=imc", f"results={folder}"],
            r"Table 4 needs relpose results \(semavoid-eval \+benchmark=imc2021_paper\)",
        ),
        (["table=hpatches", f"results={tmp_path / 'none'}"], "no comparison.json or results.json"),
        (["table=hpatches", f"results={folder}", "+methods.Sift=SIFT"], r"unknown paper method\(s\) \['Sift'\]"),
        (["table=hpatches", f"results={folder}", "+methods.DeDoDe=ORB"], r"no results for \['ORB'\]"),
        (["table=hpatches", f"results=[{folder},{folder}]"], "'SIFT' is in two of the results"),
        (["table=hpatches"], r"set results=\.\.\."),
    ]:
        with pytest.raises(SemavoidError, match=message):
            table(*overrides)
    with pytest.raises(MissingResourceError):
        read_results(tmp_path / "none")
    with pytest.raises(ConfigError, match="valid: "):
        paper_table("table9", {})
    assert sorted(PAPER_TABLES) == ["fig2", "table1", "table2", "table3", "table4", "table5"]


@pytest.mark.slow
def test_the_command_reports_one_line(tmp_path):
    run = subprocess.run(
        ["semavoid-paper-table", "table=table9", f"results={tmp_path}"], capture_output=True, text=True, cwd=tmp_path
    )
    assert run.returncode == 2 and run.stderr.startswith("semavoid-paper-table: error: unknown table 'table9'")
    assert run.stderr.count("\n") == 1 and not list(tmp_path.iterdir())  # no Hydra output folder, no log file


def test_the_console_script_is_declared():
    scripts = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["semavoid-paper-table"] == "semavoid.cli.paper_table:main"
    assert scripts["semavoid-export"] == "semavoid.cli.export:main"
    assert scripts["semavoid-footage"] == "semavoid.cli.footage:main"
