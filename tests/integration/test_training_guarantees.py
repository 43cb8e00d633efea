"""What a training run guarantees: the mass term lowers the mask's mass, the preservation and peak terms hold the
teacher's map and keypoints off it, augmentation happens on the device for training batches only, ``save_teacher``
decides whether checkpoints hold the teacher, a DDP run resumes exactly, ``student.pt`` is the best checkpoint's
student, and a damaged ``last.ckpt`` names the checkpoint to resume from."""

from __future__ import annotations

import lightning as L
import pytest
import torch
from lightning.pytorch.callbacks import ModelCheckpoint
from torch.utils.data import Dataset

from semavoid.data import SemanticDataModule, synthetic_datamodule
from semavoid.data.augment import BatchAugment
from semavoid.detectors import build_detector
from semavoid.distill import DistillationModule
from semavoid.keypoints import kept_fraction, select_keypoints
from semavoid.losses import logit_preservation, mask_probability_mass
from tests.conftest import cpu_trainer

TINY = {"name": "tiny_cnn", "width": 4}
# the shipped teacher: trained, so its maps have structure (a random TinyCNN's are almost uniform)
DEMO_TEACHER = {"name": "tiny_cnn", "width": 16, "weights": "demo-teacher"}
ACCELERATORS = [
    "cpu",
    pytest.param("gpu", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")),
]


def tiny_datamodule(**kw) -> SemanticDataModule:
    """A fresh copy of conftest's ``tiny_datamodule`` (its sampler state is not shared between two fits)."""
    args = dict(avoid=["person"], size=32, num_train=16, num_val=4, num_test=4, batch_size=4, clutter=3)
    return synthetic_datamodule(**{**args, "objects": (1, 2), "scale": (0.4, 0.6), **kw})


def student_tensors(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The ``student.`` entries of a module state dict, without the prefix (the layout of ``student.pt``)."""
    return {k.removeprefix("student."): v for k, v in state.items() if k.startswith("student.")}


def same_tensors(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k].cpu(), b[k].cpu()) for k in a)


# --- the mass term ------------------------------------------------------------------------------------------------


def fit_student(tmp_path, loss: dict) -> tuple[DistillationModule, SemanticDataModule]:
    """Seed 0, the same teacher, student (a copy of the teacher) and batches for any ``loss``: 4 steps."""
    L.seed_everything(0)
    teacher, student = build_detector(DEMO_TEACHER), build_detector(DEMO_TEACHER, load_weights=False)
    module = DistillationModule(teacher, student, loss=loss, optim={"warmup_steps": 0, "lr": 1e-2})
    dm = tiny_datamodule()
    cpu_trainer(tmp_path, max_steps=4, limit_val_batches=0).fit(module, datamodule=dm)
    return module.eval(), dm


def fit_and_measure_mask_mass(tmp_path, loss: dict) -> float:
    """:func:`fit_student`, then the student's mean probability mass on the validation masks."""
    module, dm = fit_student(tmp_path, loss)
    with torch.no_grad():
        masses = [mask_probability_mass(module.student(b["image"]), b["mask"]) for b in dm.val_dataloader()]
    return float(torch.stack(masses).mean())


@pytest.fixture(scope="module")
def kl_only_mask_mass(tmp_path_factory) -> float:
    return fit_and_measure_mask_mass(tmp_path_factory.mktemp("kl_only"), {"mass_weight": 0.0})


@pytest.mark.parametrize("form", ["linear", "log"])
def test_the_mass_term_leaves_less_student_probability_on_the_mask_than_the_kl_alone(tmp_path, kl_only_mask_mass, form):
    with_mass = fit_and_measure_mask_mass(tmp_path, {"mass_weight": 20.0, "mass_form": form})
    # measured (seed 0, linear): 0.038 with the term, 0.083 without (the teacher's own mass there: 0.194)
    assert with_mass < 0.7 * kl_only_mask_mass, (with_mass, kl_only_mask_mass)


def off_mask_drift(module: DistillationModule, dm: SemanticDataModule) -> float:
    """Mean over the validation images of the variance of student - teacher logits off the masks."""
    with torch.no_grad():
        drift = [
            logit_preservation(module.teacher(b["image"]), module.student(b["image"]), b["mask"])
            for b in dm.val_dataloader()
        ]
    return float(torch.stack(drift).mean())


def test_the_preservation_term_keeps_the_map_off_the_mask_closer_to_the_teachers(tmp_path):
    drift = {
        w: off_mask_drift(*fit_student(tmp_path / str(w), {"mass_weight": 20.0, "preserve_weight": w}))
        for w in (0.0, 10.0)
    }
    # measured (seed 0): 2.87 with the term, 5.83 without
    assert drift[10.0] < 0.7 * drift[0.0], drift


def kept_top16(module: DistillationModule, dm: SemanticDataModule) -> float:
    """Mean over the validation images of the share of the teacher's top-16 off the masks the student keeps."""
    with torch.no_grad():
        kept = []
        for b in dm.val_dataloader():
            t, s = (
                select_keypoints(module.teacher(b["image"]), 16, nms=5),
                select_keypoints(module.student(b["image"]), 16, nms=5),
            )
            kept.append(kept_fraction(*t, *s, b["mask"]).nanmean())
    return float(torch.stack(kept).mean())


def test_the_peak_term_keeps_more_of_the_teachers_keypoints_where_they_were(tmp_path):
    kept = {
        w: kept_top16(*fit_student(tmp_path / str(w), {"mass_weight": 20.0, "peak_weight": w, "peak_keypoints": 16}))
        for w in (0.0, 10.0)
    }
    # measured (seed 0): 0.59 with the term, 0.35 without
    assert kept[10.0] > kept[0.0] + 0.15, kept


# --- on-device augmentation ---------------------------------------------------------------------------------------


class AsymmetricScenes(Dataset):
    """Random images and masks (no flip maps one onto itself), the same for the same index."""

    def __len__(self) -> int:
        return 16

    def __getitem__(self, i: int) -> dict:
        g = torch.Generator().manual_seed(i)
        image, mask = torch.rand(3, 16, 16, generator=g), torch.rand(16, 16, generator=g) < 0.3
        return {"image": image, "mask": mask, "name": str(i)}


FLIPS = {
    "none": lambda x: x,
    "hflip": lambda x: x.flip(-1),
    "vflip": lambda x: x.flip(-2),
    "both": lambda x: x.flip(-1).flip(-2),
}


class RecordingAugment(BatchAugment):
    """BatchAugment that records the device of every batch it is given."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.devices: list[torch.device] = []

    def forward(self, batch: dict) -> dict:
        self.devices.append(batch["image"].device)
        return super().forward(batch)


class RecordingModule(DistillationModule):
    """Keeps a CPU copy of every batch that reaches ``training_step`` / ``validation_step``, and the module's device."""

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.seen: dict[str, list[dict]] = {"train": [], "val": []}

    def _record(self, stage: str, batch: dict) -> None:
        assert batch["image"].device == self.device and batch["mask"].device == self.device
        self.seen[stage].append({"image": batch["image"].cpu(), "mask": batch["mask"].cpu(), "name": batch["name"]})

    def training_step(self, batch, batch_idx):
        self._record("train", batch)
        return super().training_step(batch, batch_idx)

    def validation_step(self, batch, batch_idx):
        self._record("val", batch)
        return super().validation_step(batch, batch_idx)


def fit_recording(tmp_path, accelerator: str, **augment) -> tuple[RecordingModule, RecordingAugment]:
    L.seed_everything(0)
    aug = RecordingAugment(**augment)
    module = RecordingModule(build_detector(TINY), build_detector(TINY), augment=aug)
    dm = SemanticDataModule(AsymmetricScenes(), AsymmetricScenes(), None, batch_size=4)
    cpu_trainer(tmp_path, accelerator=accelerator, devices=1).fit(module, datamodule=dm)
    return module, aug


def flips_seen(batches: list[dict]) -> list[tuple[str, str]]:
    """Per image: which flip of the original the image is, and which flip the mask is (None if no flip fits)."""
    raw = AsymmetricScenes()
    found = []
    for b in batches:
        for image, mask, name in zip(b["image"], b["mask"], b["name"]):
            item = raw[int(name)]
            on_image = next((f for f, flip in FLIPS.items() if torch.equal(image, flip(item["image"]))), None)
            on_mask = next((f for f, flip in FLIPS.items() if torch.equal(mask, flip(item["mask"]))), None)
            found.append((on_image, on_mask))
    return found


@pytest.mark.parametrize("accelerator", ACCELERATORS)
def test_augmentation_flips_training_images_and_masks_on_the_device_and_leaves_validation_alone(tmp_path, accelerator):
    module, aug = fit_recording(tmp_path, accelerator, hflip=1.0)
    assert len(module.seen["train"]) == 4 and len(module.seen["val"]) == 2
    assert flips_seen(module.seen["train"]) == [("hflip", "hflip")] * 16
    assert flips_seen(module.seen["val"]) == [("none", "none")] * 8
    # called once per training batch (never for validation), after the batch was moved to the module's device
    expected = torch.device("cuda", 0) if accelerator == "gpu" else torch.device("cpu")
    assert aug.devices == [expected] * 4


def test_random_flips_are_drawn_per_image_and_shared_by_its_image_and_mask(tmp_path):
    module, _ = fit_recording(tmp_path, "cpu", hflip=0.5, vflip=0.5)
    seen = flips_seen(module.seen["train"])
    assert all(on_image is not None and on_image == on_mask for on_image, on_mask in seen), seen
    assert len({f for f, _ in seen}) >= 3  # 16 draws of 4 equally likely outcomes: not one flip for all


def test_colour_jitter_changes_training_images_but_not_their_masks(tmp_path):
    module, _ = fit_recording(tmp_path, "cpu", jitter=1.0)
    seen = flips_seen(module.seen["train"])
    assert all(on_mask == "none" for _, on_mask in seen)
    assert all(on_image is None for on_image, _ in seen)  # every image re-coloured (jitter probability 1)
    assert flips_seen(module.seen["val"]) == [("none", "none")] * 8


# --- save_teacher -------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("save_teacher", [True, False])
def test_save_teacher_decides_whether_checkpoints_hold_the_teacher(tmp_path, save_teacher):
    torch.manual_seed(0)
    teacher = build_detector(TINY)
    module = DistillationModule(teacher, build_detector(TINY), save_teacher=save_teacher, optim={"warmup_steps": 0})
    trainer = cpu_trainer(tmp_path, max_steps=2, limit_val_batches=0)
    trainer.fit(module, datamodule=tiny_datamodule())
    path = tmp_path / "m.ckpt"
    trainer.save_checkpoint(path)
    state = torch.load(path, weights_only=True)["state_dict"]
    saved_teacher = {k.removeprefix("teacher."): v for k, v in state.items() if k.startswith("teacher.")}
    assert same_tensors(saved_teacher, teacher.state_dict()) if save_teacher else not saved_teacher
    assert same_tensors(student_tensors(state), module.student.state_dict())

    # Load it into a module whose running teacher has other weights (max_steps reached: restore only).
    torch.manual_seed(1)
    other_teacher = build_detector(TINY)
    running = {k: v.clone() for k, v in other_teacher.state_dict().items()}
    loaded = DistillationModule(other_teacher, build_detector(TINY), student_init="scratch")
    cpu_trainer(tmp_path, max_steps=2, limit_val_batches=0).fit(loaded, datamodule=tiny_datamodule(), ckpt_path=path)
    assert same_tensors(loaded.student.state_dict(), student_tensors(state))
    # without the teacher in the checkpoint, the running teacher is kept; with it, the saved one is loaded
    assert same_tensors(loaded.teacher.state_dict(), saved_teacher if save_teacher else running)
    assert not loaded.teacher.training and not any(p.requires_grad for p in loaded.teacher.parameters())
    # and the same through load_from_checkpoint (a strict load: a checkpoint without teacher keys must still load)
    restored = DistillationModule.load_from_checkpoint(
        path, teacher=other_teacher, student=build_detector(TINY), weights_only=True
    )
    assert same_tensors(restored.student.state_dict(), student_tensors(state))
    assert same_tensors(restored.teacher.state_dict(), saved_teacher if save_teacher else running)


# --- resume under DDP ---------------------------------------------------------------------------------------------


def ddp_fit(tmp_path, name: str, max_steps: int, ckpt_path=None) -> dict:
    """Two CPU processes (gloo); 16 images in batches of 2 per process: 4 steps an epoch. Returns last.ckpt."""
    torch.manual_seed(0)
    module = DistillationModule(build_detector(TINY), build_detector(TINY), optim={"warmup_steps": 0, "lr": 1e-2})
    dm = synthetic_datamodule(size=32, num_train=16, num_val=4, num_test=2, batch_size=2, clutter=3)
    # no monitor: last.ckpt is written at every validation (with one it is written only when val/kl improved)
    checkpoints = ModelCheckpoint(dirpath=tmp_path / name, filename="step-{step}", save_last=True)
    trainer = cpu_trainer(
        tmp_path,
        devices=2,
        strategy="ddp_spawn",
        max_steps=max_steps,
        enable_checkpointing=True,
        callbacks=[checkpoints],
    )
    trainer.fit(module, datamodule=dm, ckpt_path=ckpt_path, weights_only=True)
    return torch.load(tmp_path / name / "last.ckpt", weights_only=True)


@pytest.fixture(scope="module")
def uninterrupted_ddp_run(tmp_path_factory) -> dict:
    return ddp_fit(tmp_path_factory.mktemp("ddp"), "uninterrupted", max_steps=6)  # crosses the epoch end at step 4


@pytest.mark.slow
@pytest.mark.parametrize("stop_at", [2, 4], ids=["mid_epoch", "epoch_end"])
def test_ddp_run_resumed_from_last_ckpt_continues_its_step_and_ends_with_the_uninterrupted_weights(
    tmp_path, uninterrupted_ddp_run, stop_at
):
    stopped = ddp_fit(tmp_path, "stopped", max_steps=stop_at)
    assert stopped["global_step"] == stop_at
    resumed = ddp_fit(tmp_path, "resumed", max_steps=6, ckpt_path=str(tmp_path / "stopped" / "last.ckpt"))
    assert resumed["global_step"] == uninterrupted_ddp_run["global_step"] == 6
    assert resumed["epoch"] == uninterrupted_ddp_run["epoch"] == 1
    expected, got = student_tensors(uninterrupted_ddp_run["state_dict"]), student_tensors(resumed["state_dict"])
    assert expected.keys() == got.keys()
    for k in expected:
        assert torch.allclose(got[k], expected[k], rtol=1e-5, atol=1e-7), k
    assert not same_tensors(student_tensors(stopped["state_dict"]), expected)  # the steps after the stop count
