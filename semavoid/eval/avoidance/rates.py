"""Held-out avoidance: how many of a detector's top-k keypoints land on the avoided class, and how many of the
teacher's other keypoints the student keeps. The statistics and their accumulation live in :mod:`semavoid.metrics`
(shared with the validation callback); this module runs them over a loader."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

import torch
from torch import Tensor

from ...detectors.base import Detector
from ...metrics import AvoidanceMetric, avoidance_batch_stats, avoidance_keys

__all__ = ["evaluate_avoidance"]


@torch.no_grad()
def evaluate_avoidance(
    student: Detector,
    batches: Iterable[dict],
    ks: Sequence[int],
    *,
    teacher: Detector | None = None,
    nms: int = 0,
    border: int = 0,
    radius: float = 2.0,
    device: torch.device | str = "cpu",
    max_batches: int | None = None,
    on_batch: Callable[[dict, Tensor | None, Tensor], None] | None = None,
) -> dict[str, float]:
    """Mean avoidance statistics of ``student`` (and ``teacher``) over batches ``{"image", "mask"}``.

    Args:
        on_batch: called with each batch and the logits computed for it, ``(batch, teacher (B,1,H,W) or None,
            student (B,1,H,W))`` on ``device`` without gradients, so a caller draws from them without a second pass.

    Returns:
        ``{key: mean}`` for the keys of :func:`~semavoid.metrics.avoidance_keys`, NaN where no image had a value.
    """
    # this process's batches only: after a DDP fit the summary runs on rank 0 alone, where a gather would hang
    metric = AvoidanceMetric(avoidance_keys(ks, teacher=teacher is not None), sync_on_compute=False).to(device)
    for i, batch in enumerate(batches):
        if max_batches is not None and i >= max_batches:
            break
        images, mask = batch["image"].to(device), batch["mask"].to(device)
        t, s = teacher(images) if teacher is not None else None, student(images)
        metric.update(avoidance_batch_stats(s, mask, ks, teacher_logits=t, nms=nms, border=border, radius=radius))
        if on_batch is not None:
            on_batch(batch, t, s)
    means = metric.compute()
    return dict(zip(means, torch.stack(list(means.values())).tolist()))
