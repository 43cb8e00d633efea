"""Distillation that keeps a shared-backbone detector's descriptors: the loss term, detection-head-only training,
``val/desc_cos`` and the recipes."""

from __future__ import annotations

import importlib

import lightning as L
import pytest
import torch
import torch.nn.functional as F
from hydra.errors import ConfigCompositionException

from semavoid.config import parse_train_config
from semavoid.data import synthetic_datamodule
from semavoid.detectors import build_detector
from semavoid.distill import DistillationModule
from semavoid.errors import ConfigError
from semavoid.losses import descriptor_distillation
from tests.conftest import TINY_TRAIN, compose_config, cpu_trainer

FAST = {"warmup_steps": 0, "lr": 1e-2}


@pytest.fixture
def data64():
    return synthetic_datamodule(avoid=["person"], size=64, num_train=8, num_val=2, num_test=2, batch_size=2)


def xfeat_pair(**kwargs):
    torch.manual_seed(0)
    return DistillationModule(build_detector({"name": "xfeat"}), build_detector({"name": "xfeat"}), **kwargs)


def first_batch(dm):
    dm.setup("fit")
    return next(iter(dm.val_dataloader()))


def test_descriptor_loss_values_on_a_constructed_case():
    t = torch.zeros(1, 2, 2, 2)
    t[:, 0] = 3.0  # every cell (1, 0) up to scale
    s = t.clone()
    s[0, :, 0, 0] = torch.tensor([0.0, 5.0])  # orthogonal: 1 - cos = 1, |a - b|^2 = 2
    s[0, :, 0, 1] = torch.tensor([-1.0, 0.0])  # opposite: 1 - cos = 2, |a - b|^2 = 4
    none = torch.zeros(1, 2, 2, dtype=torch.bool)
    assert descriptor_distillation(s, t, none, "cosine").item() == pytest.approx(3 / 4)
    assert descriptor_distillation(s, t, none, "l2").item() == pytest.approx(6 / 4)
    masked = none.clone()
    masked[0, 0, 1] = True
    assert descriptor_distillation(s, t, masked, "cosine").item() == pytest.approx(1 / 3)
    # 1/2-resolution descriptors of a 4x4 image: one masked pixel masks its whole 2x2 cell
    pixels = torch.zeros(1, 4, 4, dtype=torch.bool)
    pixels[0, 1, 3] = True
    assert descriptor_distillation(s, t, pixels, "l2", stride=2).item() == pytest.approx(2 / 3)
    everything = torch.ones(1, 4, 4, dtype=torch.bool)
    s.requires_grad_(True)
    zero = descriptor_distillation(s, t, everything, "cosine", stride=2)
    zero.backward()
    assert zero.item() == 0 and torch.equal(s.grad, torch.zeros_like(s))
    with pytest.raises(ValueError, match="kind"):
        descriptor_distillation(s, t, none, "dot")


def test_descriptor_weight_without_descriptors_fails_at_start_up_naming_the_detector(tmp_path):
    tiny = {"name": "tiny_cnn", "width": 4}
    with pytest.raises(ConfigError, match="TinyCNN.*descriptor_dim = 0"):
        DistillationModule(build_detector(tiny), build_detector(tiny), loss={"descriptor_weight": 1.0})
    with pytest.raises(ConfigError, match="student.*TinyCNN"):
        DistillationModule(
            build_detector({"name": "xfeat"}),
            build_detector(tiny),
            student_init="scratch",
            loss={"descriptor_weight": 1.0},
        )
    with pytest.raises(ConfigError, match=r"descriptor: Invalid value 'dot', expected one of \[cosine, l2\]"):
        DistillationModule(build_detector(tiny), build_detector(tiny), loss={"descriptor": "dot"})
    with pytest.raises(ConfigCompositionException, match="student.trainable"):  # Hydra knows the choices
        compose_config(["student.trainable=head"], str(tmp_path))
    DistillationModule(build_detector(tiny), build_detector(tiny), trainable="detection_head")  # no shared part


def test_detection_head_training_keeps_shared_parameters_and_descriptors_bit_identical(tmp_path, data64):
    m = xfeat_pair(trainable="detection_head", optim=FAST, loss={"descriptor_weight": 1.0})
    head = set(m.student.detection_parameters())
    before = {k: v.clone() for k, v in m.student.named_parameters()}
    batch = first_batch(data64)
    logits0, desc0 = m.student.dense(batch["image"])
    t = cpu_trainer(tmp_path, max_steps=3, limit_val_batches=0)
    t.fit(m, datamodule=data64)
    assert t.global_step == 3
    opt_params = {id(p) for g in t.optimizers[0].param_groups for p in g["params"]}
    assert opt_params == {id(p) for n, p in m.student.named_parameters() if n in head}
    after = dict(m.student.named_parameters())
    assert all(torch.equal(before[n], after[n]) for n in before if n not in head)
    assert any(not torch.equal(before[n], after[n]) for n in head)
    m.student.eval()
    logits1, desc1 = m.student.dense(batch["image"])
    assert torch.equal(desc0, desc1)
    assert not torch.equal(logits0, logits1)


def _cosine_to_teacher_after_training(tmp_path, data64, weight: float) -> float:
    L.seed_everything(0)
    m = xfeat_pair(optim=FAST, loss={"descriptor_weight": weight})
    cpu_trainer(tmp_path, max_steps=4, limit_val_batches=0).fit(m, datamodule=data64)
    m.eval()
    with torch.no_grad():
        images = first_batch(data64)["image"]
        _, s = m.student.dense(images)
        _, t = m.teacher.dense(images)
    return F.cosine_similarity(s, t, dim=1).mean().item()


def test_descriptor_term_keeps_the_descriptors_closer_to_the_teachers(tmp_path, data64):
    free = _cosine_to_teacher_after_training(tmp_path / "free", data64, 0.0)
    kept = _cosine_to_teacher_after_training(tmp_path / "kept", data64, 10.0)
    assert free < 0.999  # with trainable=all and the KL alone the descriptors drift
    assert kept > free


def test_val_desc_cos_is_one_for_the_teachers_copy_and_absent_without_descriptors(tmp_path, data64):
    m = xfeat_pair()
    t = cpu_trainer(tmp_path, limit_val_batches=1)
    t.validate(m, datamodule=data64, verbose=False)
    assert t.callback_metrics["val/desc_cos"].item() == pytest.approx(1.0, abs=1e-5)
    assert "val/kl" in t.callback_metrics
    tiny = {"name": "tiny_cnn", "width": 4}
    t = cpu_trainer(tmp_path, limit_val_batches=1)
    t.validate(DistillationModule(build_detector(tiny), build_detector(tiny)), datamodule=data64, verbose=False)
    assert "val/desc_cos" not in t.callback_metrics


@pytest.mark.parametrize("name", ["disk", "aliked", "xfeat"])
def test_descriptor_recipes_compose_and_validate(name, tmp_path):
    cfg = compose_config([f"+recipe=misanthrope_{name}"], str(tmp_path))
    parse_train_config(cfg)
    assert cfg.teacher.name == name and cfg.student.init == "teacher" and cfg.student.trainable == "all"
    assert cfg.loss.descriptor_weight > 0 and list(cfg.data.avoid) == ["person"]
    assert cfg.trainer.max_steps == 60000 and cfg.data.batch_size == 14
    multiple = type(build_detector({"name": name})).size_multiple
    assert cfg.data.size % max(multiple, 32 if name != "disk" else 16) == 0
    # the ablation sweep -m loss.descriptor_weight=0,1 student.trainable=all,detection_head, point by point
    for weight in ("0", "1"):
        for trainable in ("all", "detection_head"):
            overrides = [f"loss.descriptor_weight={weight}", f"student.trainable={trainable}", "loss.descriptor=l2"]
            cfg = compose_config([f"+recipe=misanthrope_{name}", *overrides], str(tmp_path))
            parse_train_config(cfg)
            assert cfg.student.trainable == trainable and cfg.loss.descriptor_weight == float(weight)


def test_train_fails_at_start_up_when_the_detector_has_no_descriptors(tmp_path, monkeypatch):
    pipeline = importlib.import_module("semavoid.pipelines.train")  # the package's `train` is the function
    monkeypatch.setattr(pipeline, "instantiate_config", lambda node: pytest.fail("data built before the check"))
    cfg = compose_config(["loss.descriptor_weight=1", *TINY_TRAIN], str(tmp_path))
    with pytest.raises(ConfigError, match="loss.descriptor_weight=1.0 needs descriptors.*TinyCNN"):
        pipeline.train(cfg)


@pytest.mark.filterwarnings("ignore:You are trying to `self.log")  # no Trainer: the step alone
def test_training_step_with_the_descriptor_term_reads_nothing_on_the_host(data64, monkeypatch):
    m = xfeat_pair(loss={"descriptor_weight": 1.0})
    batch = first_batch(data64)
    reads = []
    for name in ("__bool__", "__int__", "__float__", "__index__", "item", "tolist", "cpu", "numpy"):
        original = getattr(torch.Tensor, name)

        def read(self, *a, _original=original, _name=name, **k):
            reads.append(_name)
            return _original(self, *a, **k)

        monkeypatch.setattr(torch.Tensor, name, read)
    loss = m.training_step(batch, 0)
    monkeypatch.undo()
    assert reads == []
    assert loss.requires_grad and torch.isfinite(loss)
