"""Validation callback: on-mask rates of the student's (and once the teacher's) top-k keypoints, and "kept"."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import lightning as L
import torch

from ..eval.avoidance import AvoidanceAccumulator, avoidance_batch_stats

__all__ = ["AvoidanceRate"]


class AvoidanceRate(L.Callback):
    """Logs ``val/student_on_mask@k``, ``val/kept@k`` at every validation and ``val/teacher_on_mask@k`` at the first.

    Reads the ``teacher_logits``, ``student_logits`` and ``mask`` that the module's ``validation_step`` returns.
    Values are means over validation images, reduced over all processes.

    Args:
        ks: keypoint budgets.
        nms: odd NMS window (0 = none).
        border: border pixels without keypoints.
        radius: pixels for ``kept@k``.
    """

    def __init__(self, ks: Sequence[int] = (16, 32, 64, 128, 256), nms: int = 5, border: int = 0, radius: float = 2.0):
        self.ks, self.nms, self.border, self.radius = [int(k) for k in ks], int(nms), int(border), float(radius)
        self.teacher_logged = False
        self.acc = AvoidanceAccumulator()
        self.last: dict[str, float] = {}

    def on_validation_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self.acc = AvoidanceAccumulator()

    def on_validation_batch_end(
        self,
        trainer: L.Trainer,
        pl_module: L.LightningModule,
        outputs: Any,
        batch: Any,
        batch_idx: int,
        dataloader_idx: int = 0,
    ) -> None:
        stats = avoidance_batch_stats(
            outputs["student_logits"],
            outputs["mask"],
            self.ks,
            teacher_logits=outputs["teacher_logits"],
            nms=self.nms,
            border=self.border,
            radius=self.radius,
        )
        if self.teacher_logged:
            stats = {k: v for k, v in stats.items() if not k.startswith("teacher_")}
        self.acc.update(stats)

    def on_validation_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        # A fixed key list, reduced on every process even without a batch, so no process waits alone in the reduce.
        names = ["student_on_mask", "student_count", "kept"] + (
            [] if self.teacher_logged else ["teacher_on_mask", "teacher_count"]
        )
        keys = [f"{n}@{k}" for n in names for k in self.ks]
        sums = trainer.strategy.reduce(self.acc.as_tensor(keys, pl_module.device), reduce_op="sum")
        means = {k: float(s / c) if c > 0 else float("nan") for k, s, c in zip(keys, sums[0], sums[1])}
        headline = f"student_on_mask@{self.ks[len(self.ks) // 2]}"
        for k, v in means.items():
            if "_count@" not in k:
                pl_module.log(f"val/{k}", torch.tensor(v), prog_bar=k == headline)
        self.last.update(means)
        if not trainer.sanity_checking:
            self.teacher_logged = True
