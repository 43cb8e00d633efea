"""DistillationModule: a frozen teacher, a trainable student and the masked KL between their keypoint maps."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import lightning as L
import torch
import torch.nn.functional as F
from torch import Tensor

from ..config import LossConfig, OptimConfig, loss_problems, section
from ..data.augment import BatchAugment
from ..detectors.base import Detector
from ..errors import ConfigError, DataError
from ..losses import mask_probability_mass, masked_kl_per_image, mean_over_valid
from .schedule import WarmupPlateau

__all__ = ["DistillationModule", "init_student_from_teacher"]


def init_student_from_teacher(student: Detector, teacher: Detector) -> None:
    """Copy the teacher's weights into the student; they must share the architecture exactly."""
    if type(student) is not type(teacher):
        raise ConfigError(
            f"student.init=teacher needs the same architecture: teacher is {type(teacher).__name__}, "
            f"student is {type(student).__name__} (use student.init=scratch or the same detector)"
        )
    t_state, s_state = teacher.state_dict(), student.state_dict()
    mismatch = [k for k in t_state if k not in s_state or s_state[k].shape != t_state[k].shape]
    if mismatch or set(s_state) - set(t_state):
        raise ConfigError(
            f"student.init=teacher: teacher and student differ in shape at {mismatch[:3]} "
            "(same detector class, different options?)"
        )
    student.load_state_dict(t_state)


def dilate_batch_mask(mask: Tensor, pixels: int) -> Tensor:
    """Grow a bool ``(B,H,W)`` mask by a Euclidean disc of radius ``pixels`` on the device (as
    :func:`semavoid.masks.dilate_mask` does on one image)."""
    if pixels <= 0:
        return mask
    r = torch.arange(-pixels, pixels + 1, device=mask.device)
    disc = ((r[:, None] ** 2 + r[None, :] ** 2) <= pixels**2).float()[None, None]
    return F.conv2d(mask[:, None].float(), disc, padding=pixels)[:, 0] > 0


class DistillationModule(L.LightningModule):
    """Trains ``student`` so that its spatial softmax matches the teacher's with the avoided classes removed.

    Batches are ``{"image": (B,3,H,W) in [0,1], "mask": bool (B,H,W)}``. The teacher is frozen: eval mode, no
    gradients, not in the optimizer, and left out of checkpoints unless ``save_teacher`` (it is restored from the
    running teacher when a checkpoint without it is loaded).

    Args:
        teacher: any :class:`~semavoid.detectors.Detector`.
        student: any :class:`~semavoid.detectors.Detector` (same class as the teacher when ``student_init='teacher'``).
        student_init: ``teacher`` (copy the teacher's weights) or ``scratch`` (keep the student's own init).
        loss: :class:`~semavoid.config.LossConfig` or a mapping.
        optim: :class:`~semavoid.config.OptimConfig` or a mapping.
        save_teacher: keep the teacher's weights in checkpoints.
        augment: optional on-device augmentation of training batches (flips, colour jitter).
        student_spec: the student's detector config, stored in the checkpoint so it can be rebuilt.
    """

    def __init__(
        self,
        teacher: Detector,
        student: Detector,
        *,
        student_init: str = "teacher",
        loss: LossConfig | dict | None = None,
        optim: OptimConfig | dict | None = None,
        save_teacher: bool = False,
        student_spec: dict | None = None,
        augment: BatchAugment | None = None,
    ):
        super().__init__()
        if student_init not in ("teacher", "scratch"):
            raise ConfigError(f"student_init must be 'teacher' or 'scratch', got {student_init!r}")
        self.loss_cfg = loss if isinstance(loss, LossConfig) else section(loss, LossConfig, "loss")
        self.optim_cfg = optim if isinstance(optim, OptimConfig) else section(optim, OptimConfig, "optim")
        if problems := loss_problems(self.loss_cfg):  # the same check as the CLI's start-up validation
            raise ConfigError("; ".join(problems))
        self.save_hyperparameters(
            {
                "student_init": student_init,
                "loss": asdict(self.loss_cfg),
                "optim": asdict(self.optim_cfg),
                "save_teacher": save_teacher,
                "student_spec": student_spec,
            }
        )
        self.teacher = teacher.requires_grad_(False).eval()
        self.student = student
        if student_init == "teacher":
            init_student_from_teacher(student, teacher)
        self.save_teacher = save_teacher
        self.augment = augment if augment is not None and augment.active else None
        if not any(p.requires_grad for p in student.parameters()):
            raise ConfigError(
                f"the student ({type(student).__name__}) has no trainable parameters; a weightless teacher such as "
                "'classical' needs a learnable student, e.g. student=tiny_cnn"
            )
        # Plain counters, not buffers: DDP broadcasts buffers from rank 0, which would erase the other ranks' counts.
        self.excluded_images = 0
        self.nonfinite_images = 0
        self.skipped_steps = 0
        self._skips_in_a_row = 0
        self._skip_window = False  # any micro-batch since the last optimizer step asked for a skip
        self._val_sum = torch.zeros(2, dtype=torch.float64)

    def train(self, mode: bool = True) -> DistillationModule:
        super().train(mode)
        self.teacher.eval()  # frozen statistics whatever Lightning toggles
        return self

    def forward(self, images: Tensor) -> Tensor:
        """Student logits ``(B,1,H,W)``."""
        return self.student(images)

    @torch.no_grad()
    def teacher_logits(self, images: Tensor) -> Tensor:
        """Teacher logits ``(B,1,H,W)``, without gradients."""
        return self.teacher(images)

    def on_after_batch_transfer(self, batch: dict, dataloader_idx: int) -> dict:
        # on the device, so a GPU augments the batch rather than the loader workers
        if self.augment is not None and self.trainer is not None and self.trainer.training:
            return self.augment(batch)
        return batch

    def _loss(self, batch: dict) -> tuple[Tensor, dict[str, Tensor]]:
        images, mask = batch["image"], batch["mask"]
        t = self.teacher_logits(images)
        s = self.student(images)
        train_mask = dilate_batch_mask(mask, self.loss_cfg.train_dilate)
        res = masked_kl_per_image(t, s, train_mask)
        kl = mean_over_valid(res)
        loss = kl
        c = self.loss_cfg
        if c.mass_weight > 0:
            mass = mask_probability_mass(s, train_mask)
            loss = loss + c.mass_weight * (mass if c.mass_form == "linear" else torch.log1p(mass / c.mass_floor))
        return loss, {"kl": kl.detach(), "valid": res.valid, "nonfinite": res.nonfinite, "teacher": t, "student": s}

    def training_step(self, batch: dict, batch_idx: int) -> Tensor:
        loss, out = self._loss(batch)
        # Images without a target (all masked, NaN/inf teacher) are left out of the loss and counted: per process
        # in the attributes, summed over processes in the logged per-epoch totals. Whether the optimizer step is
        # skipped is decided from counts summed over every process, so all of them skip alike; the backward still
        # runs (DDP's gradient all-reduce must happen on every process) and its gradients are dropped.
        excluded, nonfinite = (~out["valid"]).sum(), out["nonfinite"].sum()
        counts = torch.stack([out["valid"].sum(), nonfinite]).float()
        if self._trainer is not None:
            counts = self.trainer.strategy.reduce(counts, reduce_op="sum")
        skip_nonfinite = self.loss_cfg.nonfinite_teacher == "skip_step" and bool(counts[1] > 0)
        self._skip_window |= bool(counts[0] == 0) or skip_nonfinite
        self.excluded_images += int(excluded)
        self.nonfinite_images += int(nonfinite)
        b = batch["image"].shape[0]
        self.log("train/loss", loss.detach(), prog_bar=True, batch_size=b)
        self.log("train/kl", out["kl"], batch_size=b)
        for name, value in (("excluded_images", excluded), ("nonfinite_images", nonfinite)):
            self.log(f"train/{name}", value.float(), on_step=False, on_epoch=True, reduce_fx="sum", sync_dist=True)
        return loss

    def optimizer_step(self, epoch: int, batch_idx: int, optimizer: Any, optimizer_closure: Any = None) -> None:
        def closure() -> Any:
            result = optimizer_closure()
            if self._skip_window:
                # torch optimizers leave parameters without a gradient untouched (no weight decay, no moments),
                # and a None result makes AMP's GradScaler neither unscale nor step
                optimizer.zero_grad(set_to_none=True)
                return None
            return result

        optimizer.step(closure=closure)
        if self._skip_window:
            self.skipped_steps += 1
            self._skips_in_a_row += 1
            if self._skips_in_a_row >= self.loss_cfg.max_skips_in_a_row:
                raise DataError(
                    f"{self._skips_in_a_row} optimizer steps in a row had no usable target (every image masked, or "
                    "non-finite teacher logits): check the class masks (data.avoid, data.min_fraction) and the "
                    "teacher's weights and precision. The last checkpoint is kept."
                )
        else:
            self._skips_in_a_row = 0
        self._skip_window = False

    def on_train_batch_end(self, outputs: Any, batch: Any, batch_idx: int) -> None:
        # cumulative and identical on every process, so no reduction is needed
        self.log("train/skipped_steps", float(self.skipped_steps), on_step=True, on_epoch=False)

    def validation_step(self, batch: dict, batch_idx: int) -> dict[str, Tensor]:
        images, mask = batch["image"], batch["mask"]
        t = self.teacher_logits(images)
        s = self.student(images)
        res = masked_kl_per_image(t, s, mask)
        self._val_sum += torch.stack([res.kl[res.valid].sum().double().cpu(), res.valid.sum().double().cpu()])
        return {"teacher_logits": t, "student_logits": s, "mask": mask}

    def on_validation_epoch_start(self) -> None:
        self._val_sum = torch.zeros(2, dtype=torch.float64)

    def on_validation_epoch_end(self) -> None:
        total = self.trainer.strategy.reduce(self._val_sum.to(self.device), reduce_op="sum")
        val_kl = float(total[0] / total[1]) if float(total[1]) > 0 else float("nan")
        self.log("val/kl", val_kl, prog_bar=True)
        if self.trainer.sanity_checking:
            return
        sched = self.lr_schedulers()
        if isinstance(sched, WarmupPlateau):
            sched.report(val_kl)
            self.log("val/lr_scale", sched.scale)

    def configure_optimizers(self) -> dict[str, Any]:
        o = self.optim_cfg
        opt = torch.optim.AdamW(self.student.parameters(), lr=o.lr, weight_decay=o.weight_decay, betas=tuple(o.betas))
        sched = WarmupPlateau(
            opt,
            warmup_steps=o.warmup_steps,
            start_lr=o.warmup_start_lr,
            factor=o.plateau_factor,
            patience=o.plateau_patience,
            threshold=o.plateau_threshold,
            min_lr=o.min_lr,
        )
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step", "frequency": 1}}

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        checkpoint["semavoid_counters"] = {
            "excluded_images": self.excluded_images,
            "nonfinite_images": self.nonfinite_images,
            "skipped_steps": self.skipped_steps,
        }
        if not self.save_teacher:
            checkpoint["state_dict"] = {
                k: v for k, v in checkpoint["state_dict"].items() if not k.startswith("teacher.")
            }

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        counters = checkpoint.get("semavoid_counters", {})
        self.excluded_images = int(counters.get("excluded_images", 0))
        self.nonfinite_images = int(counters.get("nonfinite_images", 0))
        self.skipped_steps = int(counters.get("skipped_steps", 0))
        state = checkpoint["state_dict"]
        if not any(k.startswith("teacher.") for k in state):
            state.update({f"teacher.{k}": v for k, v in self.teacher.state_dict().items()})
