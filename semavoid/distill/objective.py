"""The training objective: the paper's masked KL plus the optional descriptor, preservation and mass terms."""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor

from ..detectors.base import Detector
from ..keypoints import select_keypoints
from ..losses import (
    MaskedKL,
    descriptor_distillation,
    logit_preservation,
    mask_probability_mass,
    masked_kl_per_image,
    mean_over_valid,
)
from ..masks.base import dilate_mask
from ..schemas import LossConfig
from .student import descriptor_stride, teacher_and_student_maps

__all__ = ["Objective", "distillation_objective", "keypoint_neighbourhoods", "objective_from_maps"]


class Objective(NamedTuple):
    """One batch's objective.

    Attributes:
        loss: scalar, what the optimizer minimises.
        kl: scalar, the masked KL term alone (detached).
        per_image: the per-image KL with its ``valid`` / ``nonfinite`` flags.
        teacher: teacher logits ``(B,1,H,W)``.
        student: student logits ``(B,1,H,W)``.
    """

    loss: Tensor
    kl: Tensor
    per_image: MaskedKL
    teacher: Tensor
    student: Tensor


def keypoint_neighbourhoods(logits: Tensor, mask: Tensor, k: int, window: int = 5) -> Tensor:
    """The ``window`` x ``window`` pixels around each of the top-``k`` keypoints (5x5 NMS) off ``mask``.

    Args:
        logits: ``(B,1,H,W)`` dense map.
        mask: bool ``(B,H,W)``; no keypoint is taken on it.
        k: keypoints per image.
        window: odd side of the neighbourhood.

    Returns:
        bool ``(B,H,W)``.
    """
    b, _, h, w = logits.shape
    kps, scores = select_keypoints(logits, k, nms=5, exclude=mask)
    index = kps[..., 1].round().long() * w + kps[..., 0].round().long()
    hits = torch.zeros(b, h * w, device=logits.device)
    hits.scatter_(1, index, (scores > float("-inf")).float())
    return F.max_pool2d(hits.view(b, 1, h, w), window, 1, window // 2)[:, 0] > 0


def distillation_objective(
    cfg: LossConfig, teacher: Detector, student: Detector, images: Tensor, mask: Tensor
) -> Objective:
    """The loss of a batch ``images`` ``(B,3,H,W)`` with class masks ``mask`` bool ``(B,H,W)``.

    The masks are grown by ``cfg.train_dilate`` for every term. Terms whose weight is 0 are not computed.
    """
    t, s, t_desc, s_desc = teacher_and_student_maps(teacher, student, images, cfg.descriptor_weight > 0)
    stride = descriptor_stride(student, images.shape[-2:], s_desc) if cfg.descriptor_weight > 0 else 1
    return objective_from_maps(cfg, t, s, mask, t_desc, s_desc, stride)


def objective_from_maps(
    cfg: LossConfig,
    t: Tensor,
    s: Tensor,
    mask: Tensor,
    t_desc: Tensor | None = None,
    s_desc: Tensor | None = None,
    stride: int = 1,
) -> Objective:
    """:func:`distillation_objective` from the teacher's and student's logits ``(B,1,H,W)`` (and dense descriptors
    on a grid of ``stride`` pixels when ``cfg.descriptor_weight > 0``)."""
    train_mask = dilate_mask(mask, cfg.train_dilate)
    res = masked_kl_per_image(t, s, train_mask)
    kl = mean_over_valid(res)
    loss = kl
    if cfg.descriptor_weight > 0:
        loss = loss + cfg.descriptor_weight * descriptor_distillation(
            s_desc, t_desc, train_mask, cfg.descriptor, stride=stride, samples=cfg.descriptor_samples
        )
    if cfg.preserve_weight > 0:
        held = train_mask
        if cfg.preserve_keypoints:
            held = held | ~keypoint_neighbourhoods(t.detach(), train_mask, cfg.preserve_keypoints)
        loss = loss + cfg.preserve_weight * logit_preservation(t, s, held)
    if cfg.mass_weight > 0:
        mass = mask_probability_mass(s, train_mask)
        loss = loss + cfg.mass_weight * (mass if cfg.mass_form == "linear" else torch.log1p(mass / cfg.mass_floor))
    return Objective(loss=loss, kl=kl.detach(), per_image=res, teacher=t, student=s)
