"""The training objective: the paper's masked KL plus the optional descriptor, preservation, peak and mass terms."""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from ..config import LossConfig
from ..detectors.base import Detector
from ..losses import (
    MaskedKL,
    descriptor_distillation,
    logit_preservation,
    mask_probability_mass,
    masked_kl_per_image,
    mean_over_valid,
)
from ..masks.base import dilate_mask
from .peaks import keypoint_neighbourhoods, peak_prominence_hinge, teacher_keypoints
from .student import descriptor_stride, teacher_and_student_maps

__all__ = ["Objective", "distillation_objective", "objective_from_maps"]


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


def distillation_objective(
    cfg: LossConfig, teacher: Detector, student: Detector, images: Tensor, mask: Tensor
) -> Objective:
    """The loss of a batch ``images`` ``(B,3,H,W)`` with class masks ``mask`` bool ``(B,H,W)``.

    The masks are grown by ``cfg.train_dilate`` for every term. Terms whose weight is 0 are not computed.
    """
    t, s, t_desc, s_desc = teacher_and_student_maps(teacher, student, images, cfg.descriptor_weight > 0)
    return objective_from_maps(cfg, t, s, mask, t_desc, s_desc, student)


def objective_from_maps(
    cfg: LossConfig,
    t: Tensor,
    s: Tensor,
    mask: Tensor,
    t_desc: Tensor | None = None,
    s_desc: Tensor | None = None,
    student: Detector | None = None,
) -> Objective:
    """:func:`distillation_objective` from the teacher's and student's logits ``(B,1,H,W)``; when
    ``cfg.descriptor_weight > 0`` also from their dense descriptors and the ``student`` that made them (its
    descriptor grid's stride)."""
    train_mask = dilate_mask(mask, cfg.train_dilate)
    res = masked_kl_per_image(t, s, train_mask)
    kl = mean_over_valid(res)
    loss = kl
    if cfg.descriptor_weight > 0:
        stride = descriptor_stride(student, tuple(t.shape[-2:]), s_desc)
        loss = loss + cfg.descriptor_weight * descriptor_distillation(
            s_desc, t_desc, train_mask, cfg.descriptor, stride=stride, samples=cfg.descriptor_samples
        )
    loss = loss + _keypoint_terms(cfg, t, s, train_mask, res.valid)
    if cfg.mass_weight > 0:
        mass = mask_probability_mass(s, train_mask)
        loss = loss + cfg.mass_weight * (mass if cfg.mass_form == "linear" else torch.log1p(mass / cfg.mass_floor))
    return Objective(loss=loss, kl=kl.detach(), per_image=res, teacher=t, student=s)


def _keypoint_terms(cfg: LossConfig, t: Tensor, s: Tensor, train_mask: Tensor, valid: Tensor) -> Tensor:
    """The preservation and peak terms; images the KL leaves out (non-finite teacher logits, all mass masked) take
    no part."""
    loss = s.new_zeros(())
    n_preserve = (cfg.preserve_keypoints or 0) if cfg.preserve_weight > 0 else 0
    n_peak = cfg.peak_keypoints if cfg.peak_weight > 0 else 0
    if n_preserve or n_peak:  # one selection serves both terms: the top-n of a top-k are its first n
        k = max(n_preserve, n_peak)
        kps, ok = teacher_keypoints(torch.nan_to_num(t.detach()), train_mask, k)
        ok = ok & valid[:, None]
    if cfg.preserve_weight > 0:
        held = train_mask | ~valid[:, None, None]
        if n_preserve:
            near = keypoint_neighbourhoods(kps[:, :n_preserve], ok[:, :n_preserve], tuple(t.shape[-2:]))
            held = held | ~near
        loss = loss + cfg.preserve_weight * logit_preservation(t, s, held)
    if cfg.peak_weight > 0:
        hinge = peak_prominence_hinge(s, kps[:, :n_peak], ok[:, :n_peak], cfg.peak_margin)
        loss = loss + cfg.peak_weight * hinge
    return loss
