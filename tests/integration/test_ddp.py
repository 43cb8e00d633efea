"""Two CPU processes (gloo, ddp_spawn) give the same validation metrics as one process on the same data."""

from __future__ import annotations

import json
import subprocess

import lightning as L
import pytest
import torch

from semavoid.callbacks import AvoidanceRate
from semavoid.data import synthetic_datamodule
from semavoid.detectors import Detector, build_detector
from semavoid.distill import DistillationModule
from tests.conftest import TINY_TRAIN, cpu_trainer


def validate(module, dm, devices):
    trainer = L.Trainer(
        accelerator="cpu",
        devices=devices,
        strategy="ddp_spawn" if devices > 1 else "auto",
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        callbacks=[AvoidanceRate(ks=[4, 8], nms=3)],
    )
    return trainer.validate(module, datamodule=dm, verbose=False)[0]


@pytest.mark.slow
def test_ddp_validation_metrics_equal_one_process():
    torch.manual_seed(0)
    spec = {"name": "tiny_cnn", "width": 4}
    module = DistillationModule(build_detector(spec), build_detector(spec), student_init="scratch")
    # 5 validation images on 2 processes: Lightning's default sampler would repeat one of them
    dm = synthetic_datamodule(size=32, num_train=8, num_val=5, num_test=2, batch_size=2, clutter=3)
    one = validate(module, dm, 1)
    two = validate(module, dm, 2)
    keys = ["val/kl", "val/student_on_mask@8", "val/teacher_on_mask@8", "val/kept@8", "val/student_on_mask@4"]
    for k in keys:
        assert two[k] == pytest.approx(one[k], rel=1e-5, abs=1e-7), k


@pytest.mark.slow
def test_ddp_training_steps_run(tmp_path):
    spec = {"name": "tiny_cnn", "width": 4}
    module = DistillationModule(build_detector(spec), build_detector(spec))
    dm = synthetic_datamodule(size=32, num_train=16, num_val=4, num_test=2, batch_size=2, clutter=3)
    before = {k: v.clone() for k, v in module.student.state_dict().items()}
    trainer = cpu_trainer(tmp_path, devices=2, strategy="ddp_spawn", max_steps=3, num_sanity_val_steps=2)
    trainer.fit(module, datamodule=dm)
    # ddp_spawn trains in child processes; their logged metrics and the trained weights come back to this one
    metrics = trainer.callback_metrics
    assert torch.isfinite(metrics["val/kl"]) and torch.isfinite(metrics["train/loss"])
    assert any(not torch.equal(before[k], v) for k, v in module.student.state_dict().items())  # the steps ran


class NaNOnRankOne(Detector):
    """A teacher whose logits are NaN on the second process only (mean-colour logits elsewhere)."""

    def logits(self, x):
        out = x.mean(1, keepdim=True).clone()
        if torch.distributed.is_initialized() and torch.distributed.get_rank() == 1:
            out[:] = float("nan")
        return out


@pytest.mark.slow
def test_ddp_nan_teacher_on_one_process_skips_the_step_on_every_process(tmp_path):
    student = build_detector({"name": "tiny_cnn", "width": 4})
    module = DistillationModule(NaNOnRankOne(), student, student_init="scratch")
    before = {k: v.clone() for k, v in student.state_dict().items()}
    dm = synthetic_datamodule(size=32, num_train=16, num_val=4, num_test=2, batch_size=2, clutter=3)
    trainer = cpu_trainer(tmp_path, devices=2, strategy="ddp_spawn", max_steps=3, limit_val_batches=0)
    trainer.fit(module, datamodule=dm)  # rank 0 alone stepping would desynchronise the replicas (or hang)
    assert trainer.callback_metrics["train/skipped_steps"] == 3  # the 3 steps ran, none updated the weights
    # ddp_spawn copies rank 0's weights back: unchanged, because rank 0 skipped too
    assert all(torch.equal(before[k], v) for k, v in module.student.state_dict().items())


@pytest.mark.slow
@pytest.mark.parametrize("strategy", ["ddp", "ddp_spawn"])
def test_a_ddp_training_run_ends_with_its_overlays_and_summary(tmp_path, strategy):
    # The whole command on two CPU processes: the overlay callback asks for the log dir (a broadcast) on every
    # process, and the held-out summary (trainer.test on rank 0 alone) measures the test split once, unpadded.
    out = tmp_path / strategy
    cmd = ["semavoid", "+recipe=demo", "trainer=ddp", *TINY_TRAIN, "trainer.devices=2", f"trainer.strategy={strategy}"]
    cmd += ["trainer.val_check_interval=1", "callbacks.overlays.every_n_validations=1", f"hydra.run.dir={out}"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=420)  # a deadlock fails, not hangs
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["num_images"] == 4 and summary["global_step"] == 4  # data.num_test=4
    assert len(list(out.rglob("overlays/step_*.png"))) == 4  # one a validation, from rank 0
