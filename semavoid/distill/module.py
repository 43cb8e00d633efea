"""DistillationModule: a frozen teacher, a trainable student and the masked KL between their keypoint maps."""

from __future__ import annotations

from typing import Any

import lightning as L
import torch
from torch import Tensor

from ..config import LossConfig, OptimConfig, StudentInit, Trainable, parse_section, plain
from ..data.augment import BatchAugment
from ..detectors.base import Detector
from ..detectors.heads import train_detection_only
from ..errors import ConfigError, DataError
from ..losses import masked_kl_per_image
from ..metrics import MaskedKLMean, compute_on_every_process
from .deferred_flag import DeferredFlag
from .objective import distillation_objective, objective_from_maps
from .schedule import WarmupPlateau
from .student import (
    check_descriptor_distillation,
    has_own_descriptors,
    held_out_outputs,
    init_student_from_teacher,
    keypoint_cosines,
    teacher_and_student_maps,
)

__all__ = ["DistillationModule", "init_student_from_teacher"]

_COUNTERS = ("excluded_images", "nonfinite_images", "skipped_steps")  # DistillationModule._counters, in order


class DistillationModule(L.LightningModule):
    """Trains ``student`` so that its spatial softmax matches the teacher's with the avoided classes removed.

    Batches are ``{"image": (B,3,H,W) in [0,1], "mask": bool (B,H,W)}``. The teacher is frozen: eval mode, no
    gradients, not in the optimizer, and left out of checkpoints unless ``save_teacher`` (it is restored from the
    running teacher when a checkpoint without it is loaded).

    Args:
        teacher: any :class:`~semavoid.detectors.Detector`.
        student: any :class:`~semavoid.detectors.Detector` (same class as the teacher when ``student_init='teacher'``).
        student_init: ``teacher`` (copy the teacher's weights) or ``scratch`` (keep the student's own init).
        loss: :class:`~semavoid.config.LossConfig` or a mapping (checked by it).
        optim: :class:`~semavoid.config.OptimConfig` or a mapping (checked by it).
        save_teacher: keep the teacher's weights in checkpoints.
        augment: optional on-device augmentation of training batches (flips, colour jitter).
        student_spec: the student's detector config, stored in the checkpoint so it can be rebuilt.
        trainable: ``all`` or ``detection_head`` (only :func:`~semavoid.detectors.train_detection_only`'s
            parameters are optimised; everything shared with the descriptors stays bit-identical).
        desc_k, desc_nms: keypoints per image (and NMS window) of ``val/desc_cos``, the mean cosine between student
            and teacher descriptors at the teacher's top unmasked keypoints (logged when both have descriptors).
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
        trainable: str = "all",
        desc_k: int = 512,
        desc_nms: int = 3,
    ):
        super().__init__()
        student_init = str(StudentInit.parse(student_init, "student_init"))
        trainable = str(Trainable.parse(trainable, "trainable"))
        self.loss_cfg = loss if isinstance(loss, LossConfig) else parse_section(LossConfig, loss, "loss")
        self.optim_cfg = optim if isinstance(optim, OptimConfig) else parse_section(OptimConfig, optim, "optim")
        self.save_hyperparameters(  # plain values: checkpoints are read back with weights_only=True
            {
                "student_init": student_init,
                "loss": plain(self.loss_cfg),
                "optim": plain(self.optim_cfg),
                "save_teacher": save_teacher,
                "student_spec": student_spec,
                "trainable": trainable,
            }
        )
        self.teacher, self.student = teacher.requires_grad_(False).eval(), student
        check_descriptor_distillation(teacher, student, self.loss_cfg.descriptor_weight)
        if student_init == "teacher":
            init_student_from_teacher(student, teacher)
        # the shared part keeps the values it has now (the teacher's, with student_init=teacher) bit for bit
        self._trainable = train_detection_only(student) if trainable == "detection_head" else None
        # no loss reaches them (they would get no gradient, so AdamW skips them anyway); frozen, DDP waits for none
        for name in student.unused_parameters(dense=self.loss_cfg.descriptor_weight > 0):
            student.get_parameter(name).requires_grad_(False)
        self.desc_k, self.desc_nms = desc_k, desc_nms
        self.val_desc_cos = MaskedKLMean() if has_own_descriptors(teacher, student) else None  # a masked mean
        self.save_teacher = save_teacher
        self.augment = augment if augment is not None and augment.active else None
        if not any(p.requires_grad for p in student.parameters()):
            raise ConfigError(
                f"the student ({type(student).__name__}) has no trainable parameters; a weightless teacher such as "
                "'classical' needs a learnable student, e.g. student=tiny_cnn"
            )
        # Plain tensors, not buffers: DDP broadcasts buffers from rank 0, which would erase the other ranks' counts.
        # On the training device, so counting costs no copy to the host; read as ints through the properties.
        self._counters = torch.zeros(len(_COUNTERS), dtype=torch.long)
        self._skips_in_a_row = 0
        self._skip_window: Tensor | None = None  # any micro-batch since the last optimizer step asked for a skip
        self._skip_flag = DeferredFlag()
        self.val_kl = MaskedKLMean()  # the validation KL, summed over processes; it drives checkpoints and the LR
        self.val_loss = MaskedKLMean()  # the training objective on the validation batches (a mean over images)
        self.test_kl = MaskedKLMean(sync_on_compute=False)  # the held-out KL: its trainer.test runs in one process

    @property
    def excluded_images(self) -> int:
        """Training images this process left out of the loss (no target, or non-finite teacher logits), all steps."""
        return int(self._counters[0])

    @property
    def nonfinite_images(self) -> int:
        """Training images this process found with NaN/inf teacher logits, all steps."""
        return int(self._counters[1])

    @property
    def skipped_steps(self) -> int:
        """Optimizer steps skipped (no target in the batch, or non-finite teacher logits with ``skip_step``)."""
        return int(self._counters[2])

    def train(self, mode: bool = True) -> DistillationModule:
        super().train(mode)
        self.teacher.eval()  # frozen statistics whatever Lightning toggles
        return self

    def forward(self, images: Tensor) -> Tensor:
        """Student logits ``(B,1,H,W)``."""
        return self.student(images)

    def on_after_batch_transfer(self, batch: dict, dataloader_idx: int) -> dict:
        # on the device, so a GPU augments the batch rather than the loader workers
        if self.augment is not None and self.trainer is not None and self.trainer.training:
            return self.augment(batch)
        return batch

    def _loss(self, batch: dict) -> tuple[Tensor, dict[str, Tensor]]:
        o = distillation_objective(self.loss_cfg, self.teacher, self.student, batch["image"], batch["mask"])
        res = o.per_image
        parts = {"kl": o.kl, "valid": res.valid, "nonfinite": res.nonfinite, "teacher": o.teacher, "student": o.student}
        return o.loss, parts

    def on_fit_start(self) -> None:
        # a private copy on the device: ddp_spawn hands the module's CPU tensors to its workers in shared memory
        self._counters = self._counters.to(self.device, copy=True)

    def _sum_over_processes(self, t: Tensor) -> Tensor:
        if self._trainer is None or self.trainer.world_size == 1:
            return t
        if torch.distributed.is_available() and torch.distributed.is_initialized():
            # not strategy.reduce: its barrier blocks the host until the device has caught up (NCCL)
            torch.distributed.all_reduce(t)
            return t
        return self.trainer.strategy.reduce(t, reduce_op="sum")

    def training_step(self, batch: dict, batch_idx: int) -> Tensor:
        loss, out = self._loss(batch)
        # Images without a target (all masked, NaN/inf teacher) are left out of the loss and counted: per process
        # in the attributes, summed over processes in the logged per-epoch totals. Whether the optimizer step is
        # skipped is decided from counts summed over every process, so all of them skip alike; the backward still
        # runs (DDP's gradient all-reduce must happen on every process) and its gradients are dropped. All of it
        # stays on the device: optimizer_step reads the decision once.
        valid, nonfinite = out["valid"], out["nonfinite"]
        excluded, n_nonfinite = (~valid).sum(), nonfinite.sum()
        self._counters[:2] += torch.stack([excluded, n_nonfinite])
        counts = self._sum_over_processes(torch.stack([valid.sum(), n_nonfinite]))
        skip = counts[0] == 0
        if self.loss_cfg.nonfinite_teacher == "skip_step":
            skip = skip | (counts[1] > 0)
        self._skip_window = skip if self._skip_window is None else self._skip_window | skip
        self._skip_flag.stage(self._skip_window)
        b = batch["image"].shape[0]
        self.log("train/loss", loss.detach(), prog_bar=True, batch_size=b)
        self.log("train/kl", out["kl"], batch_size=b)
        for name, value in (("excluded_images", excluded), ("nonfinite_images", n_nonfinite)):
            self.log(f"train/{name}", value.float(), on_step=False, on_epoch=True, reduce_fx="sum", sync_dist=True)
        return loss

    def optimizer_step(self, epoch: int, batch_idx: int, optimizer: Any, optimizer_closure: Any = None) -> None:
        skip = False

        def closure() -> Any:
            nonlocal skip
            result = optimizer_closure()
            # The step's one host sync, after the backward is queued: a torch optimizer skips only by not being
            # called (a masked update still moves its moments, weight decay and step count). Without gradients it
            # leaves the parameters untouched, and a None result makes AMP's GradScaler neither unscale nor step.
            skip = self._skip_flag.read()
            if skip:
                optimizer.zero_grad(set_to_none=True)
                return None
            return result

        optimizer.step(closure=closure)
        self._skip_window = None
        if not skip:
            self._skips_in_a_row = 0
            return
        self._counters[2] += 1
        self._skips_in_a_row += 1
        if self._skips_in_a_row >= self.loss_cfg.max_skips_in_a_row:
            raise DataError(
                f"{self._skips_in_a_row} optimizer steps in a row had no usable target (every image masked, or "
                "non-finite teacher logits): check the class masks (data.avoid, data.min_fraction) and the "
                "teacher's weights and precision. The last checkpoint is kept."
            )

    def on_train_batch_end(self, outputs: Any, batch: Any, batch_idx: int) -> None:
        # cumulative and identical on every process, so no reduction is needed; a device tensor, so no copy
        self.log("train/skipped_steps", self._counters[2].float(), on_step=True, on_epoch=False)

    def validation_step(self, batch: dict, batch_idx: int) -> dict[str, Tensor]:
        images, mask = batch["image"], batch["mask"]
        t, s, t_desc, s_desc = teacher_and_student_maps(
            self.teacher, self.student, images, self.val_desc_cos is not None
        )
        objective = objective_from_maps(self.loss_cfg, t, s, mask, t_desc, s_desc, self.student).loss.detach()
        self.val_loss.update(objective.expand(len(images)), torch.ones(len(images), dtype=torch.bool, device=t.device))
        if self.val_desc_cos is not None:
            cos, valid = keypoint_cosines(
                self.teacher, self.student, t, t_desc, s_desc, mask, self.desc_k, self.desc_nms
            )
            self.val_desc_cos.update(cos.flatten(), valid.flatten())
        res = masked_kl_per_image(t, s, mask)
        self.val_kl.update(res.kl, res.valid)
        return {"teacher_logits": t, "student_logits": s, "mask": mask}

    def on_validation_epoch_start(self) -> None:
        self.val_kl.reset()
        self.val_loss.reset()
        if self.val_desc_cos is not None:
            self.val_desc_cos.reset()

    def on_validation_epoch_end(self) -> None:
        val_kl = compute_on_every_process(self.val_kl)  # summed over processes: every one gets here
        self.log("val/kl", val_kl.float(), prog_bar=True)  # float32, as a logged Python float would be
        self.log("val/loss", compute_on_every_process(self.val_loss).float())  # the whole objective
        if self.val_desc_cos is not None:
            self.log("val/desc_cos", compute_on_every_process(self.val_desc_cos).float())
        if self.trainer.sanity_checking:
            return
        sched = self.lr_schedulers()
        if isinstance(sched, WarmupPlateau):
            sched.report(float(val_kl))  # the plateau bookkeeping is on the host: one copy per validation
            self.log("val/lr_scale", sched.scale)

    def test_step(self, batch: dict, batch_idx: int) -> dict[str, Tensor]:
        """Both maps for :class:`~semavoid.callbacks.HeldOutSummary` (the held-out summary); logs ``test/kl``."""
        out = held_out_outputs(self.teacher, self.student, batch)
        res = masked_kl_per_image(out["teacher_logits"], out["student_logits"], out["mask"])
        self.test_kl.update(res.kl, res.valid)
        return out

    def on_test_epoch_start(self) -> None:
        self.test_kl.reset()

    def on_test_epoch_end(self) -> None:
        self.log("test/kl", self.test_kl.compute().float())

    def configure_optimizers(self) -> dict[str, Any]:
        o = self.optim_cfg
        params = self._trainable if self._trainable is not None else self.student.parameters()
        opt = torch.optim.AdamW(params, lr=o.lr, weight_decay=o.weight_decay, betas=tuple(o.betas))
        sched = WarmupPlateau(
            opt,
            warmup_steps=o.warmup_steps,
            start_lr=o.warmup_start_lr,
            factor=o.plateau_factor,
            patience=o.plateau_patience,
            threshold=o.plateau_threshold,
            min_lr=o.min_lr,
            decay_steps=o.decay_steps,
        )
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step", "frequency": 1}}

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        checkpoint["semavoid_counters"] = dict(zip(_COUNTERS, self._counters.tolist()))  # one host copy a save
        if not self.save_teacher:
            checkpoint["state_dict"] = {
                k: v for k, v in checkpoint["state_dict"].items() if not k.startswith("teacher.")
            }

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        counters = checkpoint.get("semavoid_counters", {})
        self._counters = torch.tensor([int(counters.get(n, 0)) for n in _COUNTERS], device=self._counters.device)
        state = checkpoint["state_dict"]
        if not any(k.startswith("teacher.") for k in state):
            state.update({f"teacher.{k}": v for k, v in self.teacher.state_dict().items()})
