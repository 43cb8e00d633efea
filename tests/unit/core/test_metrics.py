"""semavoid.metrics: device-side accumulation of the avoidance statistics and the validation KL."""

from __future__ import annotations

import ast
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from semavoid import load_detector
from semavoid.callbacks import AvoidanceRate
from semavoid.eval import evaluate_avoidance
from semavoid.eval.avoidance.benchmark import AvoidanceConfig, run_avoidance
from semavoid.eval.avoidance.data import synthetic_records
from semavoid.eval.core.cache import FeatureCache
from semavoid.eval.summary.held_out import write_summary
from semavoid.features.dense import DetectorFeatures
from semavoid.features.semantic_filter import PlainExtractor
from semavoid.keypoints import on_mask_fraction
from semavoid.metrics import (
    AvoidanceMetric,
    MaskedKLMean,
    avoidance_batch_stats,
    avoidance_keys,
    compute_on_every_process,
    on_mask_stats,
)
from tests.conftest import REPO

PACKAGE = REPO / "semavoid"


def imported_modules(path: Path) -> set[str]:
    """Modules a file imports, relative ones resolved against ``semavoid``."""
    out = set()
    package = ["semavoid", *path.relative_to(PACKAGE).parent.parts]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            out.add(".".join([*base, *([node.module] if node.module else [])]))
    return out


def test_metrics_sit_below_callbacks_and_eval():
    above = ("semavoid.eval", "semavoid.callbacks", "semavoid.cli", "semavoid.distill")
    assert not [m for m in imported_modules(PACKAGE / "metrics.py") if m.startswith(above)]
    for path in (PACKAGE / "callbacks").glob("*.py"):
        assert not [m for m in imported_modules(path) if m.startswith(("semavoid.eval", "semavoid.cli"))], path


def test_avoidance_metric_is_a_nan_aware_mean_over_batches():
    torch.manual_seed(0)
    keys = ["a", "b"]
    metric = AvoidanceMetric(keys)
    batches = [{"a": torch.rand(4), "b": torch.rand(4)} for _ in range(3)]
    batches[1]["a"][2] = float("nan")
    batches[2]["b"][:] = float("nan")
    batches.append({"a": torch.rand(2)})  # a batch may lack a key
    for b in batches:
        metric.update(b)
    out = metric.compute()
    assert list(out) == keys
    for k in keys:
        values = torch.cat([b[k] for b in batches if k in b])
        assert out[k].item() == pytest.approx(values[torch.isfinite(values)].double().mean().item())
    metric.reset()
    assert torch.isnan(compute_on_every_process(metric)["a"])  # a process without a batch: NaN, and no warning
    with pytest.raises(KeyError, match="not tracked"):
        metric.update({"c": torch.rand(2)})


def test_masked_kl_mean_ignores_images_without_a_target():
    metric = MaskedKLMean()
    metric.update(torch.tensor([1.0, 5.0, 3.0]), torch.tensor([True, False, True]))
    metric.update(torch.tensor([2.0]), torch.tensor([True]))
    assert metric.compute().item() == pytest.approx(2.0)
    metric.reset()
    metric.update(torch.tensor([1.0]), torch.tensor([False]))
    assert torch.isnan(metric.compute())


def test_batch_stats_follow_the_key_order_and_evaluate_averages_them():
    torch.manual_seed(0)
    ks = [4, 8]
    student, teacher = torch.randn(2, 1, 16, 16), torch.randn(2, 1, 16, 16)
    mask = torch.zeros(2, 16, 16, dtype=torch.bool)
    mask[:, :8] = True
    stats = avoidance_batch_stats(student, mask, ks, teacher_logits=teacher, nms=3)
    assert list(stats) == avoidance_keys(ks)
    assert list(avoidance_batch_stats(student, mask, ks)) == avoidance_keys(ks, teacher=False)

    batch = {"image": torch.rand(2, 3, 16, 16), "mask": mask}
    net = torch.nn.Conv2d(3, 1, 3, padding=1)
    means = evaluate_avoidance(net, [batch, batch], ks, teacher=net, nms=3)
    one = avoidance_batch_stats(net(batch["image"]), mask, ks, teacher_logits=net(batch["image"]), nms=3)
    assert list(means) == avoidance_keys(ks)
    for k, v in one.items():
        v = v.float()
        assert means[k] == pytest.approx(v[torch.isfinite(v)].mean().item(), nan_ok=True), k


def test_numpy_on_mask_stats_is_on_mask_fraction_in_float64():
    rng = np.random.default_rng(0)
    mask = rng.random((30, 37)) > 0.5
    kp = np.round(rng.random((17, 2)) * [40, 34] * 2) / 2 - 2  # half-integers round to even, off-image ones clip
    frac, count = on_mask_stats(kp.astype(np.float32), mask)
    t_frac, t_count = on_mask_fraction(
        torch.from_numpy(kp)[None].float(), torch.zeros(1, 17), torch.from_numpy(mask)[None]
    )
    assert count == int(t_count[0]) and frac == count / 17 and frac == pytest.approx(float(t_frac[0]))
    assert np.isnan(on_mask_stats(np.zeros((0, 2)), mask)[0]) and on_mask_stats(np.zeros((0, 2)), mask)[1] == 0


def test_validation_summary_and_benchmark_agree_on_the_same_scenes(tmp_path):
    """The three paths share one on-mask implementation: given the benchmark's parameters (3x3 NMS, its budgets, its
    scenes with >= 1% person pixels as 8-bit images) validation and the summary give the benchmark's figures."""
    ks, n, nms, size = [10, 50], 8, 3, 64
    records, _ = synthetic_records(["person"], 0.01, n, seed=0, size=size)
    images = torch.stack([torch.from_numpy(r["render"]()).permute(2, 0, 1).float() / 255 for r in records])
    masks = torch.from_numpy(np.stack([r["mask"] for r in records]))
    batches = [{"image": images[i : i + 4], "mask": masks[i : i + 4]} for i in range(0, len(records), 4)]
    teacher, student = load_detector("demo-teacher").eval(), load_detector("demo-student").eval()
    nets = {"teacher": teacher, "student": student}

    conf = AvoidanceConfig(source="synthetic", ks=ks, num_images=n, size=size, max_keypoints=max(ks))
    methods = {name: DetectorFeatures(det, {"name": "none"}, max(ks), nms=nms) for name, det in nets.items()}
    bench = {name: run_avoidance(FeatureCache(None, PlainExtractor(m)), conf, tmp_path) for name, m in methods.items()}
    assert bench["teacher"].info["protocol"]["keypoints"]["nms"] == nms

    val = AvoidanceRate(ks, nms=nms)
    module, trainer = SimpleNamespace(device=torch.device("cpu"), log=lambda *a, **k: None), SimpleNamespace()
    trainer.sanity_checking = False
    val.on_validation_epoch_start(trainer, module)
    with torch.no_grad():
        for i, b in enumerate(batches):
            out = {"teacher_logits": teacher(b["image"]), "student_logits": student(b["image"]), "mask": b["mask"]}
            val.on_validation_batch_end(trainer, module, out, b, i)
    val.on_validation_epoch_end(trainer, module)

    summary = write_summary(tmp_path / "s", teacher, student, batches, avoid=["person"], ks=ks, k=50, nms=nms)
    assert summary["num_images"] == len(records) == bench["teacher"].metrics["images"]
    for k in ks:
        for name in ("teacher", "student"):
            expected = bench[name].metrics[f"on_mask@{k}"]
            assert val.last[f"{name}_on_mask@{k}"] == pytest.approx(expected, abs=1e-7)
            assert summary["curve"][f"{name}_on_mask@{k}"] == pytest.approx(expected, abs=1e-6)
            assert val.last[f"{name}_count@{k}"] == pytest.approx(bench[name].metrics[f"count_on_mask@{k}"])
        assert summary["curve"][f"kept@{k}"] == pytest.approx(val.last[f"kept@{k}"], abs=1e-6)
    assert bench["teacher"].metrics["on_mask@50"] > 0.05  # the teacher does land on people: the test can fail


def test_the_summary_draws_its_overlays_from_the_measured_logits(tmp_path):
    torch.manual_seed(0)
    nets = {name: torch.nn.Conv2d(3, 1, 3, padding=1) for name in ("teacher", "student")}
    calls = dict.fromkeys(nets, 0)
    for name, net in nets.items():
        net.register_forward_hook(lambda *_, name=name: calls.__setitem__(name, calls[name] + 1))
    mask = torch.zeros(6, 16, 16, dtype=torch.bool)
    mask[:, :5] = True
    batches = [{"image": torch.rand(6, 3, 16, 16), "mask": mask} for _ in range(3)]
    write_summary(tmp_path, nets["teacher"], nets["student"], batches, avoid=["person"], ks=[4], k=4, nms=3)
    assert calls == {"teacher": 3, "student": 3}  # one pass a batch: the overlays reuse the first one's logits
    assert (tmp_path / "overlays.png").is_file()
