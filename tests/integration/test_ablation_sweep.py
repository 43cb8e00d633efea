"""Ablations as Hydra sweeps over the ``ablation`` group: the table of their summaries, written at the sweep's end by
semavoid.cli.sweep.AblationTable, and the checks at the sweep's start."""

import json
import subprocess
import sys

import pytest

from semavoid.errors import ConfigError
from semavoid.pipelines.ablations import (
    AblationJob,
    ablation_overrides,
    ablation_summary,
    check_ablation,
    format_ablation_table,
)
from tests.conftest import TINY_TRAIN, compose_config, run_cli

PACKAGED = [{"schema": "pkg", "path": "semavoid.conf", "provider": "main"}]
MAIN = {"teacher_on_mask": 0.2, "student_on_mask": 0.01, "kept_unmasked": 0.9, "reduction": 20.0,
        "teacher_mma@3": 0.7, "student_mma@3": 0.6, "student_cross_mma@3": 0.5, "seed": 0}  # fmt: skip


def test_the_table_holds_the_main_run_each_ablation_and_the_missing_ones(tmp_path):
    naive = {**MAIN, "student_on_mask": 0.02, "student_mma@3": 0.65, "student_cross_mma@3": 0.4, "reduction": 10.0}
    jobs = [
        AblationJob("none", [], tmp_path / "none", MAIN),
        AblationJob("naive", ["loss.descriptor_weight=0.0"], tmp_path / "naive", naive),
        AblationJob("frozen", ["student.trainable=detection_head"], None, None),
    ]
    summary = ablation_summary(jobs)
    assert summary["student_mma@3"] == 0.6 and summary["naive_mma@3"] == 0.65 and summary["naive_reduction"] == 10.0
    assert summary["naive_cross_mma@3"] == 0.4 and "frozen_on_mask" not in summary
    assert summary["ablations"] == {"naive": ["loss.descriptor_weight=0.0"], "frozen": jobs[2].overrides}
    assert summary["missing"] == ["frozen"]
    lines = format_ablation_table(summary, ["none", "naive", "frozen"]).splitlines()
    assert lines[0] == "| run | on_mask | kept_unmasked | reduction | mma@3 | cross_mma@3 |"
    assert lines[2] == "| teacher | 20% |  |  | 70% |  |"
    assert lines[3] == "| student | 1% | 90% | 20x | 60% | 50% |"
    assert lines[4] == "| naive | 2% | 90% | 10x | 65% | 40% |"
    assert lines[5].startswith("| frozen | missing: no summary.json |") and lines[5].count("|") == lines[0].count("|")
    # without the main run the teacher's figures come from another job
    alone = ablation_summary([AblationJob("none", [], None, None), jobs[1]])
    assert alone["missing"] == ["none"] and alone["teacher_mma@3"] == 0.7 and "student_mma@3" not in alone


def test_an_ablation_whose_keys_something_later_overrides_is_refused(tmp_path):
    assert ablation_overrides("naive", PACKAGED) == ["loss.descriptor_weight=0.0", "student.trainable=all"]
    assert ablation_overrides("none", PACKAGED) == []
    check_ablation(compose_config(["+recipe=demo_shared", "ablation=naive"], str(tmp_path)), "naive", PACKAGED)
    cfg = compose_config(["+recipe=demo_shared", "ablation=naive", "loss.descriptor_weight=1"], str(tmp_path))
    with pytest.raises(ConfigError, match="ablation=naive sets loss.descriptor_weight=0.0 .* has 1.0"):
        check_ablation(cfg, "naive", PACKAGED)
    with pytest.raises(ConfigError, match="ablation=student"):
        check_ablation(cfg, "student", PACKAGED)


@pytest.mark.slow
def test_a_sweep_over_another_key_with_the_ablations_is_refused_before_training(tmp_path):
    res = run_cli(["+recipe=demo_shared", "seed=0,1", f"hydra.sweep.dir={tmp_path}/sweep"], cwd=tmp_path)
    assert res.returncode == 2 and "swept with seed" in res.stderr and "Traceback" not in res.stderr
    res = run_cli(["+recipe=demo_shared", "loss.descriptor_weight=1", f"hydra.sweep.dir={tmp_path}/s"], cwd=tmp_path)
    assert res.returncode == 2 and "ablation=naive sets loss.descriptor_weight" in res.stderr
    assert not (tmp_path / "s" / "none").exists()  # refused before the main run trained


@pytest.mark.slow
def test_a_real_sweep_writes_the_table_and_a_rewrite_lists_a_missing_job(tmp_path):
    sweep = tmp_path / "sweep"
    args = ["-m", "+recipe=demo", *TINY_TRAIN, "trainer.max_steps=2", "ablation=none,naive", f"hydra.sweep.dir={sweep}"]
    res = run_cli(args, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    summary = json.loads((sweep / "summary.json").read_text())
    main, naive = (json.loads((sweep / str(i) / "summary.json").read_text()) for i in (0, 1))
    assert summary["student_on_mask"] == main["student_on_mask"]
    assert summary["naive_on_mask"] == naive["student_on_mask"]
    assert summary["naive_kept_unmasked"] == naive["kept_unmasked"] and "missing" not in summary
    assert summary["ablations"] == {"naive": ["loss.descriptor_weight=0.0", "student.trainable=all"]}
    table = (sweep / "ablations.md").read_text()
    assert "| student |" in table and "| naive |" in table and table in res.stdout
    (sweep / "1" / "summary.json").unlink()  # as a job that stopped before its summary
    rewrite = subprocess.run(
        [sys.executable, "-m", "semavoid.cli.sweep", str(sweep)], capture_output=True, text=True, timeout=120
    )
    assert rewrite.returncode == 0, rewrite.stderr
    assert "| naive | missing: no summary.json |" in rewrite.stdout
    assert json.loads((sweep / "summary.json").read_text())["missing"] == ["naive"]
