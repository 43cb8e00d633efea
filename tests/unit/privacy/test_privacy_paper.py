"""The paper's privacy preset: its +SN rows run YOLOv8-seg, its fixed attacker's training is explicit and printed,
and one attacker can serve every budget."""

from __future__ import annotations

import json

import pytest

from semavoid.cli.evaluate import evaluate
from semavoid.errors import ConfigError
from semavoid.eval.core.registry import benchmark_config, get_benchmark
from semavoid.privacy.config import PrivacyConfig
from semavoid.privacy.report import write_report
from semavoid.privacy.sparse import HKT, LKT, budget
from tests.conftest import compose_eval

PAPER = ["+benchmark=privacy_paper"]


def test_the_paper_privacy_preset_composes():
    cfg = compose_eval(PAPER, "/tmp/unused")
    conf = benchmark_config(get_benchmark("privacy"), dict(cfg.benchmark))
    assert conf.attack == "fixed" and conf.attacker_features == "dedode" and conf.source == "prw"
    assert conf.prw_full_frames and conf.num_audit == 0 and conf.budgets == {"lkt": LKT, "hkt": HKT}
    assert conf.refine and conf.max_keypoints >= budget(1080, 1920, HKT)


def test_the_paper_preset_filters_sn_rows_with_yolov8_seg_and_keeps_the_oracle_by_name():
    sf = compose_eval(PAPER, "/tmp/unused").semantic_filter
    assert sf.masks._target_ == "semavoid.masks.SegNetMaskSource" and sf.masks.backend == "ultralytics"
    assert list(sf.masks.avoid) == ["person"] and sf.mode == "filter"
    assert compose_eval([*PAPER, "semantic_filter=gt"], "/tmp/unused").semantic_filter.masks == "gt"
    assert compose_eval(["+benchmark=privacy"], "/tmp/unused").semantic_filter.masks == "gt"  # other presets: as before
    weights = compose_eval([*PAPER, "semantic_filter.masks.model=yolov8x-seg.pt"], "/tmp/unused")
    assert weights.semantic_filter.masks.model == "yolov8x-seg.pt"


def test_the_paper_preset_without_segmentation_weights_names_the_key_before_running(tmp_path):
    over = [*PAPER, "compare=[dedode,dedode+SN]"]
    with pytest.raises(ConfigError, match=r"semantic_filter.masks needs \['model'\]; set semantic_filter.masks.model="):
        evaluate(compose_eval(over, str(tmp_path)))
    assert not any(tmp_path.iterdir())  # refused before the first method ran


def test_the_fixed_attackers_training_is_explicit_in_the_preset_and_printed(tmp_path):
    preset = compose_eval(PAPER, "/tmp/unused").benchmark
    base = compose_eval(["+benchmark=privacy"], "/tmp/unused").benchmark
    # set by the preset itself, not inherited from the adaptive defaults
    assert (preset.attacker_budgets, preset.lr, preset.batch_size, preset.steps) == ("all", 1e-4, 4, 100000)
    assert (base.attacker_budgets, base.lr, base.batch_size, base.steps) == ("each", 2e-3, 8, 400)
    conf = benchmark_config(get_benchmark("privacy"), dict(preset))
    write_report(tmp_path, conf, _metrics(conf))
    text = (tmp_path / "privacy_report.md").read_text()
    assert "one attacker for every budget, trained on dedode features" in text
    assert "100000 steps, batch 4, Adam with learning rate 0.0001, 256 x 256" in text and "ORACLE" not in text
    write_report(tmp_path, PrivacyConfig(), _metrics(PrivacyConfig()), oracle=True)
    text = (tmp_path / "privacy_report.md").read_text()
    assert "adaptive, one attacker per budget" in text and "400 steps, batch 8" in text
    assert "+SN masks: the benchmark's ground-truth class masks (semantic_filter=gt), an ORACLE" in text


def _metrics(conf: PrivacyConfig) -> dict[str, float]:
    keys = ("psnr_in", "psnr_out", "ssim_in", "ssim_out", "mae_in", "mae_out", "error_ratio", "keypoints_in_mask",
            "ink_in_mask")  # fmt: skip
    return {"images_audited": 2.0} | {f"{k}@{b}": 0.5 for k in keys for b in conf.budgets}


@pytest.mark.slow  # one tiny compare run: about 15 s on 2 CPU cores
def test_one_fixed_attacker_serves_every_budget(tmp_path, monkeypatch):
    import semavoid.privacy.benchmark as benchmark
    from semavoid.privacy import fixed_attacker

    fixed_attacker.reset()
    calls = []
    real = benchmark.train_attack
    monkeypatch.setattr(benchmark, "train_attack", lambda *a: calls.append(a) or real(*a))
    over = [
        "+benchmark=privacy", "benchmark.size=32", "benchmark.num_attack=8", "benchmark.num_audit=2",
        "benchmark.steps=2", "benchmark.base_channels=8", "benchmark.depth=2", "benchmark.budgets={hkt: 0.05}",
        "compare=[demo_teacher,demo_student,demo_teacher+SN]", "compare_overrides={descriptor: {name: patch, size: 3}}",
        "benchmark.attacker_features=demo_teacher", "benchmark.attacker_overrides={descriptor: {name: patch, size: 3}}",
        "benchmark.attack=fixed", "benchmark.attacker_budgets=all",
    ]  # fmt: skip
    res = evaluate(compose_eval(over, str(tmp_path)))
    assert [c[2].name for c in calls] == ["fixed-all.ckpt"]  # once, for lkt and hkt alike
    assert len(calls[0][0]) == 2 * 8  # the 8 attack images at each of the two budgets
    for label in ("demo-teacher", "demo-student", "demo-teacher+SN(oracle)"):
        info = json.loads((tmp_path / label / "info.json").read_text())
        assert info["attacker_budgets"] == "all" and info["attack_training"]["steps"] == 2
        assert "psnr_in@lkt" in res[label] and "psnr_in@hkt" in res[label]
        report = (tmp_path / label / "privacy_report.md").read_text()
        assert "one attacker for every budget" in report and ("ORACLE" in report) == label.endswith("(oracle)")
    with pytest.raises(ConfigError, match=r"attacker_budgets must be one of \['each', 'all'\]"):
        evaluate(compose_eval([*over, "benchmark.attacker_budgets=some"], str(tmp_path / "bad")))
