import pytest
import torch

from semavoid.callbacks import AvoidanceRate, KeypointOverlays
from semavoid.detectors import Detector, build_detector
from semavoid.distill import DistillationModule, WarmupPlateau
from semavoid.errors import ConfigError, DataError
from tests.conftest import cpu_trainer as trainer


def tiny(width=4):
    return build_detector({"name": "tiny_cnn", "width": width})


def test_student_init_from_teacher_copies_weights_and_scratch_does_not():
    teacher = tiny()
    m = DistillationModule(teacher, tiny(), student_init="teacher")
    assert all(torch.equal(a, b) for a, b in zip(m.teacher.state_dict().values(), m.student.state_dict().values()))
    m = DistillationModule(tiny(), tiny(), student_init="scratch")
    assert not all(torch.equal(a, b) for a, b in zip(m.teacher.state_dict().values(), m.student.state_dict().values()))


def test_init_from_teacher_needs_the_same_architecture():
    with pytest.raises(ConfigError, match="same architecture"):
        DistillationModule(build_detector({"name": "classical"}), tiny(), student_init="teacher")
    with pytest.raises(ConfigError, match="no trainable parameters"):
        DistillationModule(build_detector({"name": "classical"}), build_detector({"name": "classical"}))
    with pytest.raises(ConfigError, match="differ in shape"):
        DistillationModule(tiny(4), tiny(8), student_init="teacher")


def test_training_updates_only_the_student_and_keeps_teacher_frozen(tmp_path, tiny_datamodule):
    teacher = tiny()
    before = {k: v.clone() for k, v in teacher.state_dict().items()}
    m = DistillationModule(teacher, tiny(), student_init="teacher", optim={"warmup_steps": 0, "lr": 1e-2})
    student_before = {k: v.clone() for k, v in m.student.state_dict().items()}
    callbacks = [AvoidanceRate(ks=[4, 8], nms=3), KeypointOverlays(k=8, nms=3, every_n_validations=1)]
    t = trainer(tmp_path, callbacks=callbacks)
    t.fit(m, datamodule=tiny_datamodule)
    assert t.global_step == 4
    assert all(torch.equal(before[k], v) for k, v in m.teacher.state_dict().items())
    assert not m.teacher.training and not any(p.requires_grad for p in m.teacher.parameters())
    assert any(not torch.equal(student_before[k], v) for k, v in m.student.state_dict().items())
    opt_params = {id(p) for g in t.optimizers[0].param_groups for p in g["params"]}
    assert opt_params == {id(p) for p in m.student.parameters()}
    logged = t.callback_metrics
    assert {"val/kl", "val/student_on_mask@8", "val/kept@8", "train/loss"} <= set(logged)
    assert callbacks[1].last_path is not None and callbacks[1].last_path.is_file()


def test_checkpoint_leaves_out_the_teacher_and_restores_it(tmp_path, tiny_datamodule):
    m = DistillationModule(tiny(), tiny(), student_init="teacher")
    t = trainer(tmp_path, max_steps=2, enable_checkpointing=True)
    t.fit(m, datamodule=tiny_datamodule)
    path = tmp_path / "m.ckpt"
    t.save_checkpoint(path)
    ckpt = torch.load(path, weights_only=True)
    assert ckpt["state_dict"] and not any(k.startswith("teacher.") for k in ckpt["state_dict"])
    assert "teacher" not in ckpt["hyper_parameters"] and "student" not in ckpt["hyper_parameters"]
    m2 = DistillationModule(tiny(), tiny(), student_init="scratch")
    t2 = trainer(tmp_path, max_steps=3)
    t2.fit(m2, datamodule=tiny_datamodule, ckpt_path=str(path))
    assert t2.global_step == 3


def test_plateau_counts_validations_in_lightning(tmp_path, tiny_datamodule):
    # threshold 0.99: nothing after the first validation counts as an improvement.
    m = DistillationModule(
        tiny(), tiny(), optim={"warmup_steps": 0, "lr": 1e-3, "plateau_patience": 2, "plateau_threshold": 0.99}
    )
    t = trainer(tmp_path, max_steps=12)
    t.fit(m, datamodule=tiny_datamodule)
    sched = t.lr_scheduler_configs[0].scheduler
    assert isinstance(sched, WarmupPlateau) and sched.num_reports == 6
    assert sched.reductions == [3, 5]
    assert t.optimizers[0].param_groups[0]["lr"] == pytest.approx(1e-3 / 4)


def test_val_loss_is_the_whole_objective_on_the_validation_batches(tmp_path, tiny_datamodule):
    logged = {}
    for name, loss in {"kl": {}, "extras": {"mass_weight": 5.0, "preserve_weight": 1.0}}.items():
        m = DistillationModule(tiny(), tiny(), student_init="scratch", loss=loss)
        t = trainer(tmp_path / name, max_steps=2)
        t.fit(m, datamodule=tiny_datamodule)
        logged[name] = {k: float(v) for k, v in t.callback_metrics.items() if k in ("val/kl", "val/loss")}
    # the KL alone: the same number; extra terms only add to it
    assert logged["kl"]["val/loss"] == pytest.approx(logged["kl"]["val/kl"], rel=1e-5)
    assert logged["extras"]["val/loss"] > logged["extras"]["val/kl"] + 1e-4


class NaNFirstImage(Detector):
    """A teacher whose first image of every batch has NaN logits."""

    def logits(self, x):
        out = x.mean(1, keepdim=True).clone()
        out[0] = float("nan")
        return out


def test_nan_teacher_skips_the_step_and_training_continues(tmp_path, tiny_datamodule):
    m = DistillationModule(NaNFirstImage(), tiny(), student_init="scratch")
    before = {k: v.clone() for k, v in m.student.state_dict().items()}
    t = trainer(tmp_path, max_steps=3)
    t.fit(m, datamodule=tiny_datamodule)
    assert t.global_step == 3 and m.skipped_steps == 3 and m.nonfinite_images == 3
    assert all(torch.equal(before[k], v) for k, v in m.student.state_dict().items())  # no decay, no moments
    assert not t.optimizers[0].state  # AdamW never stepped
    assert t.callback_metrics["train/skipped_steps"] == 3


def test_nan_teacher_images_only_leave_the_loss_with_skip_image(tmp_path, tiny_datamodule):
    m = DistillationModule(NaNFirstImage(), tiny(), student_init="scratch", loss={"nonfinite_teacher": "skip_image"})
    before = {k: v.clone() for k, v in m.student.state_dict().items()}
    trainer(tmp_path, max_steps=3).fit(m, datamodule=tiny_datamodule)
    assert m.nonfinite_images == 3 and m.excluded_images >= 3 and m.skipped_steps == 0
    assert all(torch.isfinite(p).all() for p in m.student.parameters())
    assert any(not torch.equal(before[k], v) for k, v in m.student.state_dict().items())


def test_too_many_skipped_steps_in_a_row_stop_with_a_clear_error(tmp_path, tiny_datamodule):
    m = DistillationModule(NaNFirstImage(), tiny(), student_init="scratch", loss={"max_skips_in_a_row": 2})
    with pytest.raises(DataError, match="2 optimizer steps in a row had no usable target"):
        trainer(tmp_path, max_steps=5).fit(m, datamodule=tiny_datamodule)


def test_all_masked_batches_are_counted_not_nan(tmp_path):
    from semavoid.data import SemanticDataModule

    class AllMasked(torch.utils.data.Dataset):
        def __len__(self):
            return 8

        def __getitem__(self, i):
            return {"image": torch.rand(3, 16, 16), "mask": torch.ones(16, 16, dtype=torch.bool), "name": str(i)}

    dm = SemanticDataModule(AllMasked(), AllMasked(), None, batch_size=4)
    m = DistillationModule(tiny(), tiny())
    t = trainer(tmp_path, max_steps=2)
    t.fit(m, datamodule=dm)
    assert m.excluded_images == 8 and torch.isfinite(t.callback_metrics["train/loss"])
    assert m.skipped_steps == 2  # nothing to learn from: the optimizer did not step


def test_bf16_autocast_on_cpu_trains_with_finite_loss(tmp_path, tiny_datamodule):
    m = DistillationModule(tiny(), tiny())
    t = trainer(tmp_path, max_steps=2, precision="bf16-mixed")
    t.fit(m, datamodule=tiny_datamodule)
    assert torch.isfinite(t.callback_metrics["train/loss"]) and torch.isfinite(t.callback_metrics["val/kl"])


def test_tensorboard_logger_receives_overlays(tmp_path, tiny_datamodule):
    pytest.importorskip("tensorboard")
    import cv2
    from lightning.pytorch.loggers import TensorBoardLogger
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    m = DistillationModule(tiny(), tiny())
    cb = KeypointOverlays(k=8, nms=3, every_n_validations=1)
    t = trainer(tmp_path, max_steps=2, logger=TensorBoardLogger(str(tmp_path), name="tb"), callbacks=[cb])
    t.fit(m, datamodule=tiny_datamodule)
    events = list((tmp_path / "tb").rglob("events.out.tfevents.*"))
    assert len(events) == 1 and cb.last_path.is_file()
    # the event file holds the overlay as an image summary at the step of the PNG, with the PNG's size
    acc = EventAccumulator(str(events[0]), size_guidance={"images": 0})
    acc.Reload()
    assert "val/overlays" in acc.Tags()["images"]
    image = acc.Images("val/overlays")[-1]
    png = cv2.imread(str(cb.last_path))
    assert (image.height, image.width) == png.shape[:2] and image.step == t.global_step
    assert cb.last_path.name == f"step_{image.step:07d}.png"


def test_skipped_steps_under_a_grad_scaler_neither_unscale_nor_step(tmp_path, tiny_datamodule):
    # The fp16 GradScaler path that a GPU takes ("16-mixed"), run on the CPU with a CPU scaler: a skipped step
    # must not leave the scaler half-way (unscaled without update), or the next step fails.
    from lightning.pytorch.plugins.precision import MixedPrecision

    class NaNEveryOtherBatch(Detector):
        calls = 0

        def logits(self, x):
            out = x.mean(1, keepdim=True).clone()
            type(self).calls += 1
            if type(self).calls % 2 == 1:
                out[0] = float("nan")
            return out

    m = DistillationModule(NaNEveryOtherBatch(), tiny(), student_init="scratch")
    scaler = torch.amp.GradScaler("cpu")
    t = trainer(tmp_path, max_steps=4, limit_val_batches=0, plugins=[MixedPrecision("16-mixed", "cpu", scaler=scaler)])
    t.fit(m, datamodule=tiny_datamodule)
    assert m.skipped_steps == 2
    assert {int(s["step"]) for s in t.optimizers[0].state.values()} == {2}  # AdamW stepped on the 2 good batches
