"""The terms on the detection logit maps: the masked KL of the Misanthrope paper, the avoided mass and the
preservation of the teacher's logits.

All maps are dense logit maps over pixels. Probabilities are spatial softmaxes over all ``H*W`` pixels of an image.
Everything is computed in float32 with log-sum-exp, so AMP inputs (float16/bfloat16) and very large logits give
finite results.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

__all__ = [
    "MaskedKL",
    "masked_distillation_kl",
    "masked_kl_per_image",
    "logit_preservation",
    "mean_over_valid",
    "mask_probability_mass",
]


class MaskedKL(NamedTuple):
    """Per-image result of :func:`masked_kl_per_image`.

    Attributes:
        kl: ``(B,)`` float32 KL(P̂_T ‖ P_S) per image; 0 where ``valid`` is False.
        valid: ``(B,)`` bool, False for images without a target (every pixel masked, or non-finite teacher logits).
        nonfinite: ``(B,)`` bool, True where the teacher logits held NaN or +inf (such images are not valid).
    """

    kl: Tensor
    valid: Tensor
    nonfinite: Tensor


def _flatten_maps(logits: Tensor, name: str) -> Tensor:
    if logits.dim() == 4:
        if logits.shape[1] != 1:
            raise ValueError(f"{name} must be (B,1,H,W) or (B,H,W), got {tuple(logits.shape)}")
        logits = logits[:, 0]
    if logits.dim() != 3:
        raise ValueError(f"{name} must be (B,1,H,W) or (B,H,W), got {tuple(logits.shape)}")
    return logits.flatten(1).float()


def _flatten_mask(mask: Tensor, like: Tensor) -> Tensor:
    if mask.dim() == 4:
        mask = mask[:, 0]
    if mask.dtype != torch.bool:
        raise TypeError(f"mask must be a bool tensor (True = class to avoid), got {mask.dtype}")
    flat = mask.flatten(1)
    if flat.shape != like.shape:
        raise ValueError(f"mask has {tuple(mask.shape)} pixels, logits have {tuple(like.shape)} (flattened)")
    return flat


def masked_kl_per_image(teacher_logits: Tensor, student_logits: Tensor, mask: Tensor) -> MaskedKL:
    """KL(P̂_T ‖ P_S) for every image of a batch.

    P_T is the spatial softmax of the teacher's logits, zeroed where ``mask`` is True and renormalised; P_S is the
    spatial softmax of the student's logits. Zeroing then renormalising the softmax equals a softmax over the
    unmasked pixels only, which is how it is computed (log-sum-exp of the logits with masked pixels at -inf).

    Args:
        teacher_logits: ``(B,1,H,W)`` or ``(B,H,W)``; treated as a constant (no gradient flows to it).
        student_logits: same shape as ``teacher_logits``.
        mask: bool ``(B,H,W)`` or ``(B,1,H,W)``, True on pixels of the classes to avoid.

    Returns:
        :class:`MaskedKL` with ``kl`` ``(B,)``, ``valid`` ``(B,)`` and ``nonfinite`` ``(B,)``.
    """
    t = _flatten_maps(teacher_logits, "teacher_logits").detach()
    s = _flatten_maps(student_logits, "student_logits")
    if t.shape != s.shape:
        raise ValueError(
            f"teacher and student maps differ: {tuple(teacher_logits.shape)} vs {tuple(student_logits.shape)}"
        )
    m = _flatten_mask(mask, t)

    # Softmax over the unmasked pixels (masked ones at -inf) equals the paper's zero-and-renormalise. The fused
    # softmax kernels are faster than log-sum-exp built from separate ops and just as stable.
    pt = torch.softmax(t.masked_fill(m, float("-inf")), dim=1)  # exactly 0 on masked pixels
    # A row without target (all masked / all -inf) or with NaN/+inf teacher logits comes out NaN somewhere; its sum
    # tells which (one reduction). The sum of a valid row is 1.
    total = pt.sum(dim=1)
    valid = torch.isfinite(total)
    # Branch-free (no host sync): all -inf rows are "no target"; rows holding NaN or +inf (unmasked) are flagged as
    # non-finite. A valid row holds neither, so both lines leave valid rows unchanged.
    nonfinite = ((torch.isnan(t) | torch.isposinf(t)) & ~m).any(dim=1)
    pt = torch.where(valid[:, None], pt, torch.zeros_like(pt))
    # clamped: a -inf student logit (fp16 overflow, eps=0 maps) on a zero-target pixel must give 0, not 0 * -inf
    log_ps = torch.log_softmax(s, dim=1).clamp_min(torch.finfo(torch.float32).min)
    # KL = sum pt log pt - sum pt log ps; xlogy gives 0 * log 0 = 0 on masked pixels.
    # (the cross term as a batched dot product: one BLAS call, no temporary map)
    kl = torch.xlogy(pt, pt).sum(dim=1) - torch.linalg.vecdot(pt, log_ps, dim=1)
    return MaskedKL(kl=kl, valid=valid, nonfinite=nonfinite)


def masked_distillation_kl(
    teacher_logits: Tensor, student_logits: Tensor, mask: Tensor, *, return_excluded: bool = False
) -> Tensor | tuple[Tensor, Tensor]:
    """The Misanthrope loss: mean over images of KL(P̂_T ‖ P_S).

    Images without a target (mask covers every pixel that carries teacher mass, or NaN/inf teacher logits) are left
    out of the mean. If no image of the batch has a target the result is a zero that still depends on the student's
    logits, so ``backward()`` works and gives zero gradients.

    Args:
        teacher_logits: ``(B,1,H,W)`` or ``(B,H,W)`` teacher logits.
        student_logits: same shape, student logits (the only input that receives gradients).
        mask: bool ``(B,H,W)`` or ``(B,1,H,W)``, True = class to avoid.
        return_excluded: also return the number of excluded images as a 0-dim int64 tensor.

    Returns:
        scalar float32 loss, or ``(loss, n_excluded)``.

    Example:
        >>> import torch
        >>> from semavoid import masked_distillation_kl
        >>> _ = torch.manual_seed(0)
        >>> teacher = torch.randn(2, 1, 16, 16)
        >>> mask = torch.zeros(2, 16, 16, dtype=torch.bool)
        >>> mask[:, :8] = True  # the top half is the class to avoid
        >>> avoids = teacher.clone()
        >>> avoids[:, :, :8] = -30.0  # the teacher off the mask, (almost) no mass on it: the target itself
        >>> round(float(masked_distillation_kl(teacher, avoids, mask)), 6)
        0.0
        >>> student = torch.randn(2, 1, 16, 16, requires_grad=True)
        >>> loss = masked_distillation_kl(teacher, student, mask)
        >>> loss.shape, loss.item() > 0  # a scalar
        (torch.Size([]), True)
    """
    res = masked_kl_per_image(teacher_logits, student_logits, mask)
    n_valid = res.valid.sum()
    loss = res.kl[res.valid].sum() / n_valid if bool(n_valid > 0) else student_logits.float().sum() * 0.0
    if return_excluded:
        return loss, (~res.valid).sum()
    return loss


def mean_over_valid(res: MaskedKL) -> Tensor:
    """Mean of ``res.kl`` over the valid images; a zero still attached to the student's graph if none is valid."""
    # kl is 0 (and attached to the student's graph) on invalid images, so no branch and no device sync is needed
    return res.kl.sum() / res.valid.sum().clamp_min(1)


def mask_probability_mass(student_logits: Tensor, mask: Tensor) -> Tensor:
    """Mean over images of the student's spatial-softmax mass on masked pixels, in [0, 1].

    An optional extra term beside the KL (off in the paper's recipes). The KL's gradient on a masked pixel is
    P_S(p); this term's is ``P_S(p) (1 - m)`` (m = the mass), so weighting it ``w`` pushes masked pixels down about
    ``1 + w`` times harder; it also raises the unmasked logits by ``P_S(p) m`` each.

    Args:
        student_logits: ``(B,1,H,W)`` or ``(B,H,W)``.
        mask: bool ``(B,H,W)`` or ``(B,1,H,W)``.

    Returns:
        scalar float32.
    """
    s = _flatten_maps(student_logits, "student_logits")
    m = _flatten_mask(mask, s)
    return (torch.softmax(s, dim=1) * m).sum(dim=1).mean()


def logit_preservation(teacher_logits: Tensor, student_logits: Tensor, mask: Tensor) -> Tensor:
    """Mean over images of the variance, over the unmasked pixels, of ``student - teacher`` logits.

    An optional extra term beside the KL (off in the paper's recipes). It is zero when the student's map off the
    mask is the teacher's up to a constant (the softmax and every keypoint ranking ignore a constant), and, unlike
    the KL, it weighs every unmasked pixel alike: the KL is dominated by the few strongest peaks and leaves the
    teacher's weaker, mid-ranked keypoints free to drift while the student learns to leave the mask. Masked pixels
    get no gradient from it; an image without unmasked pixels contributes 0.

    Args:
        teacher_logits: ``(B,1,H,W)`` or ``(B,H,W)``; treated as a constant.
        student_logits: same shape.
        mask: bool ``(B,H,W)`` or ``(B,1,H,W)``, True = class to avoid.

    Returns:
        scalar float32.
    """
    t = _flatten_maps(teacher_logits, "teacher_logits").detach()
    s = _flatten_maps(student_logits, "student_logits")
    keep = ~_flatten_mask(mask, s)
    n = keep.sum(dim=1).clamp_min(1)
    d = torch.where(keep, s - t, 0.0)  # where, not a product: masked pixels may hold NaN or inf
    mean = d.sum(dim=1) / n
    var = torch.where(keep, d - mean[:, None], 0.0).square().sum(dim=1) / n
    return var.mean()
