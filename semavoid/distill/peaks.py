"""Terms anchored on the teacher's keypoints: their neighbourhoods, and their prominence in the student's map.

A keypoint survives a ``w`` x ``w`` non-maximum suppression only while it is the largest logit of its window, and
the teacher's weaker keypoints often stand barely above the shoulder of a stronger neighbour: a small change of the
student's map moves them 1-2 px onto that shoulder and they are gone. These helpers let the objective hold exactly
those pixels.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from ..keypoints import select_keypoints

__all__ = ["keypoint_neighbourhoods", "peak_prominence_hinge", "teacher_keypoints"]


def teacher_keypoints(logits: Tensor, mask: Tensor, k: int, nms: int = 5) -> tuple[Tensor, Tensor]:
    """The top-``k`` keypoints (``nms`` x ``nms`` NMS) of ``logits`` ``(B,1,H,W)`` off ``mask`` bool ``(B,H,W)``.

    Returns:
        integer pixel positions ``(B,K,2)`` long ``(x, y)`` and a validity mask ``(B,K)`` bool (False where fewer
        than ``k`` pixels qualify).
    """
    kps, scores = select_keypoints(logits.detach(), k, nms=nms, exclude=mask)
    return kps.round().long(), scores > float("-inf")


def keypoint_neighbourhoods(keypoints: Tensor, valid: Tensor, size: tuple[int, int], window: int = 5) -> Tensor:
    """The ``window`` x ``window`` pixels around each valid keypoint.

    Args:
        keypoints: ``(B,K,2)`` long ``(x, y)`` pixel positions.
        valid: ``(B,K)`` bool.
        size: ``(H, W)`` of the map.
        window: odd side of the neighbourhood.

    Returns:
        bool ``(B,H,W)``.
    """
    (h, w), b = size, keypoints.shape[0]
    hits = torch.zeros(b, h * w, device=keypoints.device)
    hits.scatter_(1, keypoints[..., 1] * w + keypoints[..., 0], valid.float())
    return F.max_pool2d(hits.view(b, 1, h, w), window, 1, window // 2)[:, 0] > 0


def peak_prominence_hinge(
    student_logits: Tensor, keypoints: Tensor, valid: Tensor, margin: float, window: int = 5
) -> Tensor:
    """Mean over the valid keypoints p of ``relu(max_{q in W(p), q != p} s(q) - s(p) + margin)``.

    ``W(p)`` is the ``window`` x ``window`` neighbourhood of p (clipped at the image border). The term is 0 once
    every keypoint is the strict maximum of its window by ``margin`` logits, so a ``window`` NMS of the student
    returns it; it leaves the level of the map and everything outside the windows free, and it reaches masked
    pixels only where they outshine a keypoint next to them (which the KL and the mass term want lowered anyway).

    Args:
        student_logits: ``(B,1,H,W)``.
        keypoints: ``(B,K,2)`` long ``(x, y)`` pixel positions (the teacher's, see :func:`teacher_keypoints`).
        valid: ``(B,K)`` bool; invalid keypoints contribute nothing.
        margin: logits by which each keypoint should top its window.
        window: odd side of the window (the NMS the keypoints are taken with).

    Returns:
        scalar float32; 0 without valid keypoints.
    """
    if student_logits.ndim != 4 or student_logits.shape[1] != 1:
        raise ValueError(f"student_logits must be (B,1,H,W), got {tuple(student_logits.shape)}")
    b, _, h, w = student_logits.shape
    r = window // 2
    padded = F.pad(student_logits, (r, r, r, r), value=float("-inf")).flatten(1)
    pw = w + 2 * r
    centre = (keypoints[..., 1] + r) * pw + keypoints[..., 0] + r  # (B,K)
    dy, dx = torch.meshgrid(torch.arange(-r, r + 1), torch.arange(-r, r + 1), indexing="ij")
    offsets = (dy * pw + dx).flatten().to(keypoints.device)
    offsets = offsets[offsets != 0]
    around = padded.gather(1, (centre[..., None] + offsets).flatten(1)).view(b, -1, offsets.numel())
    gap = around.max(dim=2).values - padded.gather(1, centre) + margin
    weight = valid.float()
    return (F.relu(gap) * weight).sum() / weight.sum().clamp_min(1)
