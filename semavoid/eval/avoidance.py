"""Avoidance metrics: how many of a detector's top-k keypoints land on the avoided class, and how many of the
teacher's other keypoints the student keeps. Used by the validation callback and by the held-out summary."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import torch
from torch import Tensor

from ..detectors.base import Detector
from ..keypoints import kept_fraction, on_mask_fraction, select_keypoints

__all__ = ["AvoidanceAccumulator", "avoidance_batch_stats", "evaluate_avoidance"]


def avoidance_batch_stats(
    student_logits: Tensor,
    mask: Tensor,
    ks: Sequence[int],
    *,
    teacher_logits: Tensor | None = None,
    nms: int = 0,
    border: int = 0,
    radius: float = 2.0,
) -> dict[str, Tensor]:
    """Per-image avoidance statistics of one batch.

    Args:
        student_logits: ``(B,1,H,W)`` maps of the detector under test.
        mask: bool ``(B,H,W)`` exact class masks.
        ks: budgets.
        teacher_logits: optional ``(B,1,H,W)``; adds ``teacher_on_mask@k`` and ``kept@k``.
        nms, border: keypoint selection (see :func:`~semavoid.keypoints.select_keypoints`).
        radius: for ``kept@k``.

    Returns:
        ``{"student_on_mask@k": (B,), "student_count@k": (B,), ["teacher_on_mask@k", "teacher_count@k",
        "kept@k"]}``; NaN entries (images without a valid keypoint) are skipped when averaged.
    """
    out: dict[str, Tensor] = {}
    # top-k is sorted, so one selection at the largest budget serves every smaller one by its prefix
    kmax = max(int(k) for k in ks)
    s_kp, s_sc = select_keypoints(student_logits, kmax, nms=nms, border=border)
    if teacher_logits is not None:
        t_kp, t_sc = select_keypoints(teacher_logits, kmax, nms=nms, border=border)
    for k in ks:
        out[f"student_on_mask@{k}"], out[f"student_count@{k}"] = on_mask_fraction(s_kp[:, :k], s_sc[:, :k], mask)
        if teacher_logits is not None:
            out[f"teacher_on_mask@{k}"], out[f"teacher_count@{k}"] = on_mask_fraction(t_kp[:, :k], t_sc[:, :k], mask)
            out[f"kept@{k}"] = kept_fraction(t_kp[:, :k], t_sc[:, :k], s_kp[:, :k], s_sc[:, :k], mask, radius)
    return out


class AvoidanceAccumulator:
    """NaN-aware running means of per-image statistics (sums and counts, reducible across processes)."""

    def __init__(self) -> None:
        self.sums: dict[str, float] = {}
        self.counts: dict[str, int] = {}

    def update(self, stats: dict[str, Tensor]) -> None:
        """Add the per-image values of one batch."""
        for key, v in stats.items():
            v = v.detach().float()
            ok = torch.isfinite(v)
            self.sums[key] = self.sums.get(key, 0.0) + float(v[ok].sum())
            self.counts[key] = self.counts.get(key, 0) + int(ok.sum())

    def as_tensor(self, keys: Sequence[str], device: torch.device | str = "cpu") -> Tensor:
        """``(2, len(keys))`` float64 of sums and counts, e.g. for an all-reduce."""
        return torch.tensor(
            [[self.sums.get(k, 0.0) for k in keys], [float(self.counts.get(k, 0)) for k in keys]],
            dtype=torch.float64,
            device=device,
        )

    def means(self) -> dict[str, float]:
        """Mean of every key over the images where it was defined (NaN if none)."""
        return {k: (self.sums[k] / self.counts[k]) if self.counts[k] else float("nan") for k in self.sums}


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
    """Mean avoidance statistics of ``student`` (and ``teacher``) over batches ``{"image", "mask"}``."""
    acc = AvoidanceAccumulator()
    for i, batch in enumerate(batches):
        if max_batches is not None and i >= max_batches:
            break
        images, mask = batch["image"].to(device), batch["mask"].to(device)
        t = teacher(images) if teacher is not None else None
        acc.update(
            avoidance_batch_stats(student(images), mask, ks, teacher_logits=t, nms=nms, border=border, radius=radius)
        )
    return acc.means()
