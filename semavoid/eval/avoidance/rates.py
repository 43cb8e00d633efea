"""Held-out avoidance: how many of a detector's top-k keypoints land on the avoided class, and how many of the
teacher's other keypoints the student keeps. The statistics and their accumulation live in :mod:`semavoid.metrics`
(shared with the validation callback); this module runs them over a loader."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import torch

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
) -> dict[str, float]:
    """Mean avoidance statistics of ``student`` (and ``teacher``) over batches ``{"image", "mask"}``.

    The held-out summary of a training measures the same statistics with the same metric inside ``trainer.test``
    (:class:`~semavoid.callbacks.HeldOutSummary`); this function serves any detector outside a training.

    Returns:
        ``{key: mean}`` for the keys of :func:`~semavoid.metrics.avoidance_keys`, NaN where no image had a value.
    """
    # this process's batches only: a gather would wait for processes that do not run this
    metric = AvoidanceMetric(avoidance_keys(ks, teacher=teacher is not None), sync_on_compute=False).to(device)
    for i, batch in enumerate(batches):
        if max_batches is not None and i >= max_batches:
            break
        images, mask = batch["image"].to(device), batch["mask"].to(device)
        t, s = teacher(images) if teacher is not None else None, student(images)
        metric.update(avoidance_batch_stats(s, mask, ks, teacher_logits=t, nms=nms, border=border, radius=radius))
    means = metric.compute()
    return dict(zip(means, torch.stack(list(means.values())).tolist()))
