"""Descriptor distillation: a student's dense descriptors pulled towards a frozen teacher's outside the mask
(dense, or estimated from a uniform draw of cells per image)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

__all__ = ["DESCRIPTOR_LOSSES", "cell_mask", "descriptor_distillation"]

DESCRIPTOR_LOSSES = ("cosine", "l2")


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
