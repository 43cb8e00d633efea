"""The one place keypoints are chosen, and the avoidance metrics computed on them.

Training metrics, evaluation and detection all call :func:`select_keypoints`, so a "keypoint" means the same
everywhere: the ``k`` highest-scoring pixels of a dense map, optionally after non-maximum suppression, at integer
pixel positions ``(x, y)`` (column, row; pixel centres at integers).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

__all__ = ["select_keypoints", "nms_mask", "on_mask_fraction", "kept_fraction"]


def _as_maps(scores: Tensor) -> Tensor:
    if scores.dim() == 4 and scores.shape[1] == 1:
        return scores[:, 0]
    if scores.dim() == 3:
        return scores
    raise ValueError(f"scores must be (B,1,H,W) or (B,H,W), got {tuple(scores.shape)}")


def nms_mask(scores: Tensor, size: int) -> Tensor:
    """Local maxima of a score map in a ``size x size`` window.

    Args:
        scores: ``(B,H,W)`` float.
        size: odd window side; ``size <= 1`` keeps every pixel.

    Returns:
        bool ``(B,H,W)``, True at local maxima (ties all kept).
    """
    if size <= 1:
        return torch.ones_like(scores, dtype=torch.bool)
    if size % 2 == 0:
        raise ValueError(f"nms size must be odd, got {size}")
    pooled = F.max_pool2d(scores[:, None], size, stride=1, padding=size // 2)[:, 0]
    return scores >= pooled


def select_keypoints(
    scores: Tensor, k: int, *, nms: int = 0, border: int = 0, exclude: Tensor | None = None
) -> tuple[Tensor, Tensor]:
    """Top-``k`` keypoints of dense score maps.

    Any monotonic map works (logits or probabilities give the same keypoints).

    Args:
        scores: ``(B,1,H,W)`` or ``(B,H,W)``.
        k: keypoints per image, clipped to ``H*W``.
        nms: odd window of the non-maximum suppression, 0 or 1 for none.
        border: pixels at the image border that never hold a keypoint.
        exclude: optional bool ``(B,H,W)``; True pixels never hold a keypoint (the "+SN" filter).

    Returns:
        keypoints ``(B,K,2)`` float32 ``(x, y)`` in pixels and scores ``(B,K)`` in descending order,
        ``K = min(k, H*W)``. When fewer than ``K`` pixels qualify, the tail has score ``-inf``: use
        ``scores > -inf`` as the validity mask.
    """
    maps = _as_maps(scores).float()
    b, h, w = maps.shape
    keep = nms_mask(maps, nms)
    if border > 0:
        inner = torch.zeros_like(keep)
        inner[:, border : h - border, border : w - border] = True
        keep &= inner
    if exclude is not None:
        keep &= ~_as_maps(exclude).bool()
    # NaN scores never become keypoints.
    keep &= ~torch.isnan(maps)
    flat = maps.masked_fill(~keep, float("-inf")).flatten(1)
    kk = min(int(k), h * w)
    top, idx = flat.topk(kk, dim=1)
    xy = torch.stack([idx % w, torch.div(idx, w, rounding_mode="floor")], dim=-1).float()
    return xy, top


def _pixel_index(keypoints: Tensor, h: int, w: int) -> Tensor:
    x = keypoints[..., 0].round().long().clamp(0, w - 1)
    y = keypoints[..., 1].round().long().clamp(0, h - 1)
    return y * w + x


def on_mask_fraction(keypoints: Tensor, scores: Tensor, mask: Tensor) -> tuple[Tensor, Tensor]:
    """Fraction and count of valid keypoints that fall on masked pixels, per image.

    Args:
        keypoints: ``(B,K,2)`` ``(x, y)`` pixels from :func:`select_keypoints`.
        scores: ``(B,K)``; entries with score ``-inf`` are padding and ignored.
        mask: bool ``(B,H,W)``.

    Returns:
        ``(fraction (B,), count (B,))``; the fraction is NaN for an image without valid keypoints.
    """
    m = _as_maps(mask).bool()
    b, h, w = m.shape
    on = m.flatten(1).gather(1, _pixel_index(keypoints, h, w))
    valid = scores > float("-inf")  # -inf marks padding; a +inf score is a real keypoint
    count = (on & valid).sum(dim=1)
    total = valid.sum(dim=1)
    frac = count.float() / total.float().where(total > 0, torch.full_like(total.float(), float("nan")))
    return frac, count


def kept_fraction(
    teacher_kps: Tensor,
    teacher_scores: Tensor,
    student_kps: Tensor,
    student_scores: Tensor,
    mask: Tensor,
    radius: float = 2.0,
) -> Tensor:
    """Fraction of the teacher's unmasked keypoints that the student reproduces within ``radius`` pixels.

    Args:
        teacher_kps: ``(B,K,2)``; teacher_scores ``(B,K)``.
        student_kps: ``(B,L,2)``; student_scores ``(B,L)``.
        mask: bool ``(B,H,W)``; teacher keypoints on it are not counted (the student should drop them).
        radius: Euclidean distance in pixels.

    Returns:
        ``(B,)`` float; NaN for an image where the teacher has no unmasked keypoint.
    """
    m = _as_maps(mask).bool()
    _, h, w = m.shape
    t_on = m.flatten(1).gather(1, _pixel_index(teacher_kps, h, w))
    t_valid = (teacher_scores > float("-inf")) & ~t_on
    d = torch.cdist(teacher_kps.float(), student_kps.float())
    d = d.masked_fill(~(student_scores > float("-inf"))[:, None, :], float("inf"))
    hit = (d.min(dim=2).values <= radius) & t_valid
    total = t_valid.sum(dim=1).float()
    return hit.sum(dim=1).float() / total.where(total > 0, torch.full_like(total, float("nan")))
