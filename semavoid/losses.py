"""The distillation loss of the Misanthrope paper and optional extra terms.

All maps are dense logit maps over pixels. Probabilities are spatial softmaxes over all ``H*W`` pixels of an image.
Everything is computed in float32 with log-sum-exp, so AMP inputs (float16/bfloat16) and very large logits give
finite results.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor

__all__ = [
    "MaskedKL",
    "DESCRIPTOR_LOSSES",
    "cell_mask",
    "descriptor_distillation",
    "masked_distillation_kl",
    "masked_kl_per_image",
    "logit_preservation",
    "mean_over_valid",
    "mask_probability_mass",
]

DESCRIPTOR_LOSSES = ("cosine", "l2")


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


def cell_mask(mask: Tensor, grid: tuple[int, int], stride: int) -> Tensor:
    """A pixel mask on a coarser grid: a cell is masked if any of its pixels is, or if it reaches past the image.

    Args:
        mask: bool ``(B,H,W)`` or ``(B,1,H,W)`` on image pixels.
        grid: ``(h, w)`` of the grid, whose cell ``(i, j)`` covers pixels ``[i*stride, (i+1)*stride)`` (the padded
            batch of :meth:`~semavoid.detectors.Detector.dense`: padding at the bottom/right).
        stride: pixels per cell side.

    Returns:
        bool ``(B,h,w)``.
    """
    if mask.dim() == 4:
        mask = mask[:, 0]
    if mask.dtype != torch.bool:
        raise TypeError(f"mask must be a bool tensor (True = class to avoid), got {mask.dtype}")
    (h, w), (height, width) = grid, mask.shape[-2:]
    pad_h, pad_w = h * stride - height, w * stride - width
    if not (0 <= pad_h < h * stride and 0 <= pad_w < w * stride):
        raise ValueError(f"a {height}x{width} mask does not fit a {h}x{w} grid of {stride}-pixel cells")
    # padded pixels are no image: a cell that holds any is left out like a masked one
    m = F.pad(mask.float(), (0, pad_w, 0, pad_h), value=1.0)
    return (F.max_pool2d(m[:, None], stride) > 0)[:, 0] if stride > 1 else m > 0


def descriptor_distillation(
    student_desc: Tensor,
    teacher_desc: Tensor,
    mask: Tensor,
    kind: str = "cosine",
    *,
    stride: int = 1,
    samples: int | None = None,
    generator: torch.Generator | None = None,
) -> Tensor:
    """Pull a student's dense descriptors towards a frozen teacher's, on the cells outside the mask.

    Both maps are L2-normalised over channels; per cell the loss is ``1 - cos`` (``kind="cosine"``) or the squared
    L2 distance of the normalised descriptors (``kind="l2"``, ``= 2 - 2 cos``: the same minimiser, twice the
    gradient). The result is the mean over every unmasked cell of the batch; a zero still attached to the student's
    graph when no cell is unmasked. No host synchronisation.

    With ``samples = N > 0`` the mean is estimated from ``N`` cells per image, drawn uniformly without replacement
    among its unmasked cells (all of them where it has fewer). Each drawn cell of image ``b`` stands for
    ``n_b / drawn_b`` cells (``n_b`` unmasked, ``drawn_b = min(N, n_b)``), so the estimate and its gradient are
    unbiased for the dense mean, and exact when every image has at most ``N`` unmasked cells. Only the drawn cells
    are gathered, normalised and reached by the gradient, so the term's arithmetic no longer grows with ``h x w``.

    Args:
        student_desc: ``(B,D,h,w)``, the only input that receives gradients.
        teacher_desc: ``(B,D,h,w)``, treated as a constant.
        mask: bool ``(B,H,W)`` or ``(B,1,H,W)`` on image pixels (True = class to avoid); reduced to the descriptor
            grid with :func:`cell_mask` (a cell counts as masked if any of its pixels is).
        kind: ``cosine`` or ``l2``.
        stride: image pixels per descriptor cell (1 for DISK, 8 for XFeat's 1/8 map).
        samples: cells drawn per image; ``None`` or 0: every unmasked cell (the dense mean).
        generator: random source of the draw (on the maps' device); ``None``: torch's default one.

    Returns:
        scalar float32.
    """
    if kind not in DESCRIPTOR_LOSSES:
        raise ValueError(f"kind must be one of {list(DESCRIPTOR_LOSSES)}, got {kind!r}")
    if student_desc.shape != teacher_desc.shape or student_desc.dim() != 4:
        raise ValueError(
            f"student and teacher descriptors must be equal (B,D,h,w) maps, got {tuple(student_desc.shape)} and "
            f"{tuple(teacher_desc.shape)}"
        )
    if samples is not None and (isinstance(samples, bool) or not isinstance(samples, int) or samples < 0):
        raise ValueError(f"samples must be None or an int >= 0, got {samples!r}")
    keep = ~cell_mask(mask, student_desc.shape[-2:], stride)
    if samples:
        return _sampled_descriptor_distillation(student_desc, teacher_desc.detach(), keep, kind, samples, generator)
    per_cell = _descriptor_error(student_desc.float(), teacher_desc.detach().float(), kind)
    return torch.where(keep, per_cell, torch.zeros_like(per_cell)).sum() / keep.sum().clamp_min(1)


def _descriptor_error(student: Tensor, teacher: Tensor, kind: str) -> Tensor:
    """``1 - cos`` or the squared distance of the L2-normalised ``(B,D,...)`` descriptors, ``(B,...)``."""
    s, t = F.normalize(student, dim=1), F.normalize(teacher, dim=1)
    return 1 - (s * t).sum(dim=1) if kind == "cosine" else (s - t).square().sum(dim=1)


def _sampled_descriptor_distillation(
    student_desc: Tensor, teacher_desc: Tensor, keep: Tensor, kind: str, samples: int, generator: torch.Generator | None
) -> Tensor:
    """:func:`descriptor_distillation` on ``samples`` cells per image; ``keep`` ``(B,h,w)`` bool = unmasked."""
    b, d = student_desc.shape[:2]
    keep = keep.flatten(1)
    # Uniform random keys, masked cells below every unmasked one: the top N are a uniform draw without replacement
    # among the unmasked cells (and then masked ones, flagged by `drawn`, where fewer than N are unmasked). topk
    # keeps it on the device: no host sync, unlike multinomial's checks on rows with too few non-zero weights.
    keys = torch.rand(keep.shape, device=keep.device, generator=generator).masked_fill_(~keep, -1.0)
    idx = keys.topk(min(samples, keep.shape[1]), dim=1, sorted=False).indices  # (B, N)
    drawn = keep.gather(1, idx)
    # gathered before normalising: only the drawn cells are normalised, and only they get a gradient
    at = idx[:, None].expand(b, d, -1)
    per_cell = _descriptor_error(
        student_desc.flatten(2).gather(2, at).float(), teacher_desc.flatten(2).gather(2, at).float(), kind
    )  # (B, N)
    n = keep.sum(dim=1)
    weight = n / drawn.sum(dim=1).clamp_min(1)  # each drawn cell stands for n_b / drawn_b cells of its image
    return torch.where(drawn, per_cell * weight[:, None], torch.zeros_like(per_cell)).sum() / n.sum().clamp_min(1)
