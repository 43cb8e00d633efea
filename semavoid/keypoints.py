"""The one place keypoints are chosen, and the avoidance metrics computed on them.

Training metrics, evaluation and detection all call :func:`select_keypoints`, so a "keypoint" means the same
everywhere: the ``k`` best pixels of a dense map at integer pixel positions ``(x, y)`` (column, row).

Two rankings (``selection``):

- ``"nms"``: the ``k`` highest scores, optionally after non-maximum suppression (semavoid's default);
- ``"dedode"``: DeDoDe's own sampling (kornia's ``DeDoDe.detect``): the spatial softmax of the logits divided by
  the square root of its local density (:func:`coverage_scores`), then the top ``k``. It always returns
  ``min(k, H*W)`` keypoints, and spreads them out without suppressing any pixel.

Pixel convention: the centre of the pixel in column ``i``, row ``j`` is ``(i, j)`` (OpenCV, hloc's ``features.h5``,
ALIKE's HPatches evaluation). kornia's ``DeDoDe.forward`` and COLMAP put it at ``(i + 0.5, j + 0.5)``;
:func:`to_pixel_centres` converts such keypoints.
"""

from __future__ import annotations

from typing import Literal, TypeVar

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

__all__ = [
    "COLMAP_PIXEL_OFFSET",
    "SELECTIONS",
    "select_keypoints",
    "nms_mask",
    "coverage_scores",
    "to_pixel_centres",
    "on_mask_fraction",
    "kept_fraction",
]

#: semavoid puts pixel centres at integers, COLMAP at half integers: a COLMAP coordinate is a semavoid one plus this.
COLMAP_PIXEL_OFFSET = 0.5

Selection = Literal["nms", "dedode"]
#: The keypoint rankings :func:`select_keypoints` knows.
SELECTIONS: tuple[str, ...] = ("nms", "dedode")

# DeDoDe's density window: 51 taps of exp(-t^2), t in [-2, 2], in pixels whatever the image size.
_COVERAGE_TAPS = 51
_Points = TypeVar("_Points", Tensor, np.ndarray)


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


def coverage_scores(logits: Tensor) -> Tensor:
    """DeDoDe's keypoint ranking: the spatial softmax re-weighted by the inverse square root of its local density.

    The density is the softmax smoothed by a separable 51-tap Gaussian-like window (zero padding), as in kornia's
    ``sample_keypoints(increase_coverage=True)``, so a pixel in a crowded peak ranks below an isolated one of the same
    probability. The ranking is not monotonic in the logits: it needs the detector's logit map, not any score map.

    Args:
        logits: ``(B,1,H,W)`` or ``(B,H,W)`` logits; NaN pixels get probability 0, ``+inf`` ones share the mass.

    Returns:
        ``(B,H,W)`` scores in at least float32 (NaN everywhere for a map without a finite or ``+inf`` value).
    """
    maps = _as_maps(logits)
    maps = maps.to(torch.promote_types(maps.dtype, torch.float32))
    maps = torch.nan_to_num(maps, nan=float("-inf"), posinf=torch.finfo(maps.dtype).max, neginf=float("-inf"))
    b, h, w = maps.shape
    prob = maps.reshape(b, h * w).softmax(dim=-1).reshape(b, h, w)
    taps = (-(torch.linspace(-2, 2, steps=_COVERAGE_TAPS, device=maps.device, dtype=maps.dtype) ** 2)).exp()
    r = _COVERAGE_TAPS // 2
    # The offset and the factor are DeDoDe's; kept so that its ranking (and its ties) are reproduced exactly.
    density = F.conv2d((prob[:, None] + 1e-6) * 10000, taps.view(1, 1, 1, -1), padding=(0, r))
    density = F.conv2d(density, taps.view(1, 1, -1, 1), padding=(r, 0))[:, 0]
    return prob * (density + 1e-8) ** (-1 / 2)


def to_pixel_centres(keypoints: _Points, centre: float = 0.5) -> _Points:
    """Keypoints ``(...,2)`` from a convention that puts pixel ``i``'s centre at ``i + centre`` into semavoid's.

    Args:
        keypoints: ``(..., 2)`` ``(x, y)``, e.g. from kornia's ``DeDoDe.forward`` or COLMAP (``centre = 0.5``).
        centre: where the source convention puts the centre of pixel 0.

    Returns:
        the same points with pixel centres at integers (same type and shape).
    """
    return keypoints - centre


def select_keypoints(
    scores: Tensor,
    k: int,
    *,
    nms: int = 0,
    border: int = 0,
    exclude: Tensor | None = None,
    selection: Selection = "nms",
) -> tuple[Tensor, Tensor]:
    """Top-``k`` keypoints of dense score maps.

    With ``selection="nms"`` any monotonic map works (logits or probabilities give the same keypoints). With
    ``selection="dedode"`` ``scores`` must be logits: the ranking is :func:`coverage_scores` of the whole map, and
    ``border``/``exclude`` only remove pixels from it (``+SN`` keeps DeDoDe's order of the allowed pixels).

    Args:
        scores: ``(B,1,H,W)`` or ``(B,H,W)``.
        k: keypoints per image, clipped to ``H*W``.
        nms: odd window of the non-maximum suppression, 0 or 1 for none (only with ``selection="nms"``).
        border: pixels at the image border that never hold a keypoint.
        exclude: optional bool ``(B,H,W)``; True pixels never hold a keypoint (the "+SN" filter).
        selection: ``"nms"`` or ``"dedode"`` (see the module docstring).

    Returns:
        keypoints ``(B,K,2)`` float32 ``(x, y)`` in pixels and scores ``(B,K)`` in descending order (the map's
        values, or the coverage scores for ``"dedode"``), ``K = min(k, H*W)``. When fewer than ``K`` pixels
        qualify, the tail has score ``-inf``: use ``scores > -inf`` as the validity mask.

    Example:
        >>> import torch
        >>> from semavoid import select_keypoints
        >>> scores = torch.zeros(1, 1, 8, 8)
        >>> scores[0, 0, 2, 3], scores[0, 0, 2, 4], scores[0, 0, 6, 1] = 5.0, 4.0, 3.0
        >>> keypoints, values = select_keypoints(scores, 2, nms=3)  # (x=4, y=2) is suppressed by its neighbour
        >>> keypoints  # (B,K,2) x, y pixels
        tensor([[[3., 2.],
                 [1., 6.]]])
        >>> values
        tensor([[5., 3.]])
    """
    if selection not in SELECTIONS:
        raise ValueError(f"selection must be one of {list(SELECTIONS)}, got {selection!r}")
    if selection == "dedode" and nms > 1:
        raise ValueError(f"selection='dedode' spreads keypoints by their density and takes no NMS, got nms={nms}")
    raw = _as_maps(scores)
    maps = coverage_scores(raw) if selection == "dedode" else raw.float()
    b, h, w = maps.shape
    keep = nms_mask(maps, nms)
    if border > 0:
        inner = torch.zeros_like(keep)
        inner[:, border : h - border, border : w - border] = True
        keep &= inner
    if exclude is not None:
        keep &= ~_as_maps(exclude).bool()
    # NaN scores never become keypoints (nor do the pixels of a map whose coverage scores are all NaN).
    keep &= ~(torch.isnan(raw) | torch.isnan(maps))
    flat = maps.masked_fill(~keep, float("-inf")).flatten(1)
    kk = min(int(k), h * w)
    top, idx = flat.topk(kk, dim=1)
    xy = torch.stack([idx % w, torch.div(idx, w, rounding_mode="floor")], dim=-1).float()
    return xy, top


def _on_mask(keypoints: Tensor, mask: Tensor) -> Tensor:
    """Bool ``(B,K)``: whether ``mask`` ``(B,H,W)`` is set at each keypoint's nearest pixel (clipped to the image)."""
    _, h, w = mask.shape
    x = keypoints[..., 0].round().long().clamp(0, w - 1)
    y = keypoints[..., 1].round().long().clamp(0, h - 1)
    return mask.flatten(1).gather(1, y * w + x)


def on_mask_fraction(keypoints: Tensor, scores: Tensor, mask: Tensor) -> tuple[Tensor, Tensor]:
    """Fraction and count of valid keypoints that fall on masked pixels, per image.

    Args:
        keypoints: ``(B,K,2)`` ``(x, y)`` pixels from :func:`select_keypoints`.
        scores: ``(B,K)``; entries with score ``-inf`` are padding and ignored.
        mask: bool ``(B,H,W)``.

    Returns:
        ``(fraction (B,), count (B,))``; the fraction is NaN for an image without valid keypoints. It is computed in
        the keypoints' floating dtype, at least float32 (float64 keypoints, as the numpy adapter
        :func:`semavoid.metrics.on_mask_stats` passes, give the exact float64 ratio).
    """
    on = _on_mask(keypoints, _as_maps(mask).bool())
    valid = scores > float("-inf")  # -inf marks padding; a +inf score is a real keypoint
    count = (on & valid).sum(dim=1)
    total = valid.sum(dim=1).to(torch.promote_types(keypoints.dtype, torch.float32))
    frac = count.to(total.dtype) / total.where(total > 0, torch.full_like(total, float("nan")))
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
    t_on = _on_mask(teacher_kps, _as_maps(mask).bool())
    t_valid = (teacher_scores > float("-inf")) & ~t_on
    d = torch.cdist(teacher_kps.float(), student_kps.float())
    d = d.masked_fill(~(student_scores > float("-inf"))[:, None, :], float("inf"))
    hit = (d.min(dim=2).values <= radius) & t_valid
    total = t_valid.sum(dim=1).float()
    return hit.sum(dim=1).float() / total.where(total > 0, torch.full_like(total, float("nan")))
