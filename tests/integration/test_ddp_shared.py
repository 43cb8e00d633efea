"""Shared-backbone detectors (DISK, ALIKED, XFeat) under DDP: no trainable parameter is left without a gradient.

DDP without ``find_unused_parameters`` waits for a gradient of every parameter that requires one; ALIKED's SDDH head
(run at keypoints only) and XFeat's fine matcher (XFeat* matching) get none from any loss on the dense maps, so the
module freezes what :meth:`Detector.unused_parameters` names.
"""

from __future__ import annotations

import pytest
import torch

from semavoid.data import synthetic_datamodule
from semavoid.detectors import build_detector
from semavoid.distill import DistillationModule
from tests.conftest import cpu_trainer

SPECS = {"disk": {"name": "disk"}, "aliked": {"name": "aliked", "model_name": "aliked-t16"}, "xfeat": {"name": "xfeat"}}
OPTIM = {"warmup_steps": 0, "lr": 1e-3}  # full-size steps: a trained parameter visibly moves in 3 of them


def _module(name: str, trainable: str = "all", weight: float = 0.0) -> DistillationModule:
    torch.manual_seed(0)
    teacher, student = build_detector(SPECS[name]), build_detector(SPECS[name])
    return DistillationModule(teacher, student, trainable=trainable, loss={"descriptor_weight": weight}, optim=OPTIM)


@pytest.mark.parametrize("weight", [0.0, 1.0])
@pytest.mark.parametrize("name", list(SPECS))
def test_every_trainable_parameter_gets_a_gradient_from_the_loss(name, weight):
    module = _module(name, weight=weight)
    g = torch.Generator().manual_seed(0)
    images = torch.rand(2, 3, 32, 32, generator=g)
    mask = torch.zeros(2, 32, 32, dtype=torch.bool)
    mask[:, :10] = True
    loss, _ = module._loss({"image": images, "mask": mask})
    loss.backward()
    params = dict(module.student.named_parameters())
    waiting = [n for n, p in params.items() if p.requires_grad and p.grad is None]
    assert not waiting, f"DDP would wait for the gradients of {waiting[:3]}"
    frozen = sorted(n for n, p in params.items() if not p.requires_grad)
    assert frozen == sorted(module.student.unused_parameters(dense=weight > 0))
    assert (len(frozen) > 0) == (name != "disk")  # DISK's one U-Net makes keypoints and descriptors alike


def _fit_two_processes(module: DistillationModule, tmp_path) -> dict:
    dm = synthetic_datamodule(size=32, num_train=16, num_val=4, num_test=2, batch_size=2, clutter=3)
    trainer = cpu_trainer(tmp_path, devices=2, strategy="ddp_spawn", max_steps=3, limit_val_batches=0)
    trainer.fit(module, datamodule=dm)  # without the freeze: "parameters that were not used in producing the loss"
    return trainer.callback_metrics


@pytest.mark.slow
@pytest.mark.parametrize(("name", "trainable"), [("aliked", "all"), ("aliked", "detection_head"), ("xfeat", "all")])
def test_ddp_trains_a_shared_backbone_student(name, trainable, tmp_path):
    module = _module(name, trainable)
    teacher = module.teacher.state_dict()
    metrics = _fit_two_processes(module, tmp_path)
    assert torch.isfinite(metrics["train/loss"]) and metrics["train/skipped_steps"] == 0
    # ddp_spawn copies rank 0's weights back: the trained parameters moved, the untrained ones did not
    student = module.student.state_dict()
    moved = {k for k in teacher if not torch.equal(teacher[k], student[k])}
    params = dict(module.student.named_parameters())
    detection = set(module.student.detection_parameters())
    assert detection & moved, "the keypoint head did not train"
    assert not moved & set(module.student.unused_parameters())
    if trainable == "detection_head":
        assert moved <= detection | {k for k in student if k not in params}  # + the heads' BatchNorm statistics
    else:
        assert moved - detection, "the shared backbone did not train"
