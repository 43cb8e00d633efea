"""What a training run leaves behind: ``student.pt`` is the best checkpoint by val/kl, ``last.ckpt`` the latest state,
``save_teacher`` puts the teacher in both, and a damaged ``last.ckpt`` is a one-line error naming the intact one."""

from __future__ import annotations

import csv
import json
import re
import shutil
import struct
import zipfile

import pytest
import torch
from omegaconf import OmegaConf

from semavoid.config import instantiate_config
from semavoid.detectors import build_detector
from semavoid.errors import DataError
from semavoid.eval import evaluate_avoidance
from semavoid.pipelines.train import resume_path, train
from tests.conftest import TINY_TRAIN, compose_config
from tests.integration.test_training_guarantees import same_tensors, student_tensors

# --- the training pipeline: student.pt, save_teacher, damaged checkpoints ---------------------------------------------

# Validation after every step; the first step's learning rate is 1e-3 and the warm-up then climbs to 1.0, which
# wrecks the student: the validation KL is lowest at the first validation, so the best checkpoint is not the last.
DIVERGING = [
    "+recipe=demo",
    *TINY_TRAIN,
    "trainer.val_check_interval=1",
    "optim.warmup_steps=3",
    "optim.warmup_start_lr=1e-3",
    "optim.lr=1.0",
    "save_teacher=true",
    "summary.max_batches=1",
    "callbacks.overlays=null",
]


@pytest.fixture(scope="module")
def diverging_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("diverging")
    cfg = compose_config(DIVERGING, str(out))
    train(cfg)
    return out, cfg


def val_kl_by_validation(run_dir) -> list[float]:
    with open(run_dir / "csv" / "metrics.csv") as f:
        rows = [r for r in csv.DictReader(f) if r.get("val/kl")]
    return [float(r["val/kl"]) for r in sorted(rows, key=lambda r: int(r["step"]))]


def test_student_pt_holds_the_best_checkpoints_student_not_the_last_steps(diverging_run):
    out, cfg = diverging_run
    (best_path,) = (out / "checkpoints").glob("best-*.ckpt")
    best = torch.load(best_path, weights_only=True)
    final = torch.load(out / "checkpoints" / "last.ckpt", weights_only=True)
    kls = val_kl_by_validation(out)
    assert len(kls) == 4 and final["global_step"] == 4
    # best by val/kl (the i-th validation ran after step i), and not the last step
    assert best["global_step"] == 1 + kls.index(min(kls)) < final["global_step"], kls
    exported = torch.load(out / "student.pt", weights_only=True)
    assert same_tensors(exported, student_tensors(best["state_dict"]))
    assert not same_tensors(exported, student_tensors(final["state_dict"]))
    initial = build_detector(OmegaConf.to_container(cfg.teacher, resolve=True)).state_dict()  # student.init=teacher
    assert not same_tensors(exported, initial)  # the best checkpoint was trained, not the initial student


def test_last_ckpt_is_rewritten_at_every_validation_even_when_val_kl_got_worse(diverging_run):
    # ckpt_path=last must resume from the latest step, not from the best one (val/kl got worse after step 1 here)
    out, _ = diverging_run
    last = torch.load(out / "checkpoints" / "last.ckpt", weights_only=True)
    (best_path,) = (out / "checkpoints").glob("best-*.ckpt")
    best = torch.load(best_path, weights_only=True)
    assert last["global_step"] == 4 > best["global_step"]
    assert not same_tensors(student_tensors(last["state_dict"]), student_tensors(best["state_dict"]))


def test_save_teacher_true_puts_the_teachers_weights_in_the_training_checkpoints(diverging_run):
    out, cfg = diverging_run
    teacher = build_detector(OmegaConf.to_container(cfg.teacher, resolve=True)).state_dict()
    paths = sorted((out / "checkpoints").glob("*.ckpt"))
    assert len(paths) == 2 and paths[-1].name == "last.ckpt"  # best-<step>.ckpt and last.ckpt
    for path in paths:
        state = torch.load(path, weights_only=True)["state_dict"]
        saved = {k.removeprefix("teacher."): v for k, v in state.items() if k.startswith("teacher.")}
        assert same_tensors(saved, teacher), path.name


def test_the_held_out_summary_is_a_lightning_test_of_the_best_checkpoint(diverging_run):
    # trainer.test logs test/* beside val/* (same logger), and its figures are those of the best weights, not the last
    out, cfg = diverging_run
    with open(out / "csv" / "metrics.csv") as f:
        tested = [r for r in csv.DictReader(f) if r.get("test/kl")]
    assert len(tested) == 1 and float(tested[0]["test/student_on_mask@8"]) >= 0
    summary = json.loads((out / "summary.json").read_text())
    assert float(tested[0]["test/student_on_mask@8"]) == pytest.approx(summary["student_on_mask"], abs=1e-6)

    datamodule = instantiate_config(cfg.data)
    datamodule.setup("test")
    teacher = build_detector(OmegaConf.to_container(cfg.teacher, resolve=True))
    student = build_detector(OmegaConf.to_container(cfg.student.detector, resolve=True), load_weights=False)
    loader = datamodule.summary_dataloader()

    def on_mask(state) -> float:
        student.load_state_dict(state)
        stats = evaluate_avoidance(student.eval(), loader, [8], teacher=teacher.eval(), nms=5, max_batches=1)
        return stats["student_on_mask@8"]

    (best_path,) = (out / "checkpoints").glob("best-*.ckpt")
    best = student_tensors(torch.load(best_path, weights_only=True)["state_dict"])
    last = student_tensors(torch.load(out / "checkpoints" / "last.ckpt", weights_only=True)["state_dict"])
    assert on_mask(best) == pytest.approx(summary["student_on_mask"], abs=1e-6)
    assert on_mask(last) != pytest.approx(summary["student_on_mask"], abs=1e-6)  # the test can tell them apart


def truncate(path) -> None:
    """What a disk that filled up mid-write leaves: the first half of the file."""
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def flip_a_byte_in_the_middle(path) -> None:
    """One bit-rotten byte in the middle of the largest entry of the zip archive (a tensor's storage)."""
    raw = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as z:
        info = max(z.infolist(), key=lambda i: i.compress_size)
    name_len, extra_len = struct.unpack("<HH", raw[info.header_offset + 26 : info.header_offset + 30])
    raw[info.header_offset + 30 + name_len + extra_len + info.compress_size // 2] ^= 0xFF
    path.write_bytes(bytes(raw))


@pytest.mark.parametrize("damage", [truncate, flip_a_byte_in_the_middle], ids=["truncated", "flipped_byte"])
def test_resuming_from_a_damaged_last_ckpt_fails_in_one_line_naming_the_intact_best_checkpoint(
    diverging_run, tmp_path, damage
):
    out, _ = diverging_run
    run = tmp_path / "run"
    shutil.copytree(out / "checkpoints", run / "checkpoints")
    damage(run / "checkpoints" / "last.ckpt")
    (best,) = (run / "checkpoints").glob("best-*.ckpt")

    with pytest.raises(DataError) as exc:
        resume_path("last", run)
    message = str(exc.value)
    assert "\n" not in message and "truncated or corrupt" in message
    assert str(run / "checkpoints" / "last.ckpt") in message and f"ckpt_path={best}" in message
    assert resume_path(str(best), run) == str(best)  # the one it names is intact

    # train() refuses before building or training anything
    with pytest.raises(DataError, match=re.escape(f"ckpt_path={best}")):
        train(compose_config([*DIVERGING, "ckpt_path=last"], str(run)))
    assert not (run / "student.pt").exists() and not (run / "csv").exists()
