"""Validation callback: a teacher-vs-student keypoint figure (mask tinted) saved as PNG and sent to the logger."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import lightning as L
import numpy as np
from torch import Tensor

from ..keypoints import select_keypoints
from ..viz import draw_keypoints, overlay_grid

__all__ = ["KeypointOverlays", "render_overlays"]


def render_overlays(
    images: Tensor,
    mask: Tensor,
    teacher_logits: Tensor,
    student_logits: Tensor,
    k: int,
    nms: int = 5,
    max_images: int = 4,
) -> np.ndarray:
    """RGB uint8 figure: one row per image, columns teacher | student, top-``k`` keypoints, mask tinted red."""
    n = min(max_images, images.shape[0])
    t_kp, _ = select_keypoints(teacher_logits[:n], k, nms=nms)
    s_kp, _ = select_keypoints(student_logits[:n], k, nms=nms)
    rows = [
        [
            draw_keypoints(images[i], t_kp[i], mask[i], colour=(255, 255, 0)),
            draw_keypoints(images[i], s_kp[i], mask[i], colour=(0, 255, 255)),
        ]
        for i in range(n)
    ]
    return overlay_grid(rows, titles=[f"teacher top-{k}", f"student top-{k}"])


class KeypointOverlays(L.Callback):
    """Every ``every_n_validations`` validations, draws the first validation batch's keypoints.

    It draws the teacher and student logits that the module's ``validation_step`` returned for that batch (no
    network runs again), copied to the CPU only on the validations it draws.

    Writes ``<log_dir>/overlays/step_<global step>.png`` and, with a TensorBoard logger, adds the image there.

    Args:
        k: keypoints drawn per image.
        nms: NMS window used to choose them.
        max_images: rows of the figure.
        every_n_validations: how often (1 = every validation).
    """

    def __init__(self, k: int = 64, nms: int = 5, max_images: int = 4, every_n_validations: int = 5):
        self.k, self.nms, self.max_images, self.every = (
            int(k),
            int(nms),
            int(max_images),
            max(1, int(every_n_validations)),
        )
        self.num_validations = 0
        self.last_path: Path | None = None
        self._first: dict[str, Tensor] | None = None
        self._dir = Path("overlays")  # set in setup(), once the trainer knows its log dir

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        # on every process: trainer.log_dir broadcasts from rank 0, so asking on rank 0 alone leaves it waiting
        self._dir = Path(trainer.log_dir or trainer.default_root_dir) / "overlays"

    def on_validation_batch_end(
        self,
        trainer: L.Trainer,
        pl_module: L.LightningModule,
        outputs: Any,
        batch: Any,
        batch_idx: int,
        dataloader_idx: int = 0,
    ) -> None:
        if batch_idx != 0:
            return
        self._first = None
        # the validations counted so far: the one running now is drawn when they are a multiple of ``every``
        if trainer.sanity_checking or not trainer.is_global_zero or self.num_validations % self.every:
            return  # not drawn at the end of this validation: no copy to the host
        n = self.max_images
        self._first = {
            "image": batch["image"][:n].detach().cpu(),
            **{k: outputs[k][:n].detach().cpu() for k in ("mask", "teacher_logits", "student_logits")},
        }

    def on_validation_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.sanity_checking or not trainer.is_global_zero:
            return
        self.num_validations += 1
        f, self._first = self._first, None
        if f is None:  # not a validation to draw (or one without a batch)
            return
        fig = render_overlays(
            f["image"], f["mask"], f["teacher_logits"], f["student_logits"], self.k, self.nms, self.max_images
        )
        self._dir.mkdir(parents=True, exist_ok=True)
        self.last_path = self._dir / f"step_{trainer.global_step:07d}.png"
        cv2.imwrite(str(self.last_path), fig[..., ::-1])
        for logger in trainer.loggers:
            exp = getattr(logger, "experiment", None)
            if hasattr(exp, "add_image"):
                exp.add_image("val/overlays", fig, trainer.global_step, dataformats="HWC")
