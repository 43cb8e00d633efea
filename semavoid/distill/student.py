"""The student beside its teacher: initialisation from the teacher, and keeping a shared-backbone student's
descriptors (the start-up check, the one-pass maps, the descriptor grid, the validation cosine)."""

from __future__ import annotations

import torch
from torch import Tensor

from ..detectors.base import Detector
from ..errors import ConfigError
from ..keypoints import select_keypoints

__all__ = [
    "check_descriptor_distillation",
    "descriptor_stride",
    "has_own_descriptors",
    "held_out_outputs",
    "init_student_from_teacher",
    "keypoint_cosines",
    "teacher_and_student_maps",
]


def init_student_from_teacher(student: Detector, teacher: Detector) -> None:
    """Copy the teacher's weights into the student; they must share the architecture exactly."""
    if type(student) is not type(teacher):
        raise ConfigError(
            f"student.init=teacher needs the same architecture: teacher is {type(teacher).__name__}, "
            f"student is {type(student).__name__} (use student.init=scratch or the same detector)"
        )
    t_state, s_state = teacher.state_dict(), student.state_dict()
    mismatch = [k for k in t_state if k not in s_state or s_state[k].shape != t_state[k].shape]
    if mismatch or set(s_state) - set(t_state):
        raise ConfigError(
            f"student.init=teacher: teacher and student differ in shape at {mismatch[:3]} "
            "(same detector class, different options?)"
        )
    student.load_state_dict(t_state)


def teacher_and_student_maps(
    teacher: Detector, student: Detector, images: Tensor, dense: bool
) -> tuple[Tensor, Tensor, Tensor | None, Tensor | None]:
    """Teacher logits (no gradient), student logits ``(B,1,H,W)`` and, when ``dense``, both detectors' dense
    descriptors, from one pass of each network (``dense()`` rather than ``forward()`` plus ``dense()``)."""
    if not dense:
        with torch.no_grad():
            t = teacher(images)
        return t, student(images), None, None
    with torch.no_grad():
        t, t_desc = teacher.dense(images)
    s, s_desc = student.dense(images)
    return t, s, t_desc, s_desc


def held_out_outputs(teacher: Detector, student: Detector, batch: dict) -> dict[str, Tensor]:
    """What a ``test_step`` returns for :class:`~semavoid.callbacks.HeldOutSummary`: ``teacher_logits`` and
    ``student_logits`` ``(B,1,H,W)`` of ``batch["image"]``, and its ``mask`` ``(B,H,W)``."""
    images = batch["image"]
    return {"teacher_logits": teacher(images), "student_logits": student(images), "mask": batch["mask"]}


def has_own_descriptors(teacher: Detector, student: Detector) -> bool:
    """Whether both detectors have descriptors of their own, of one size (``val/desc_cos`` is defined)."""
    return teacher.descriptor_dim > 0 and teacher.descriptor_dim == student.descriptor_dim


def check_descriptor_distillation(teacher: Detector, student: Detector, weight: float) -> None:
    """Fail at start-up when ``loss.descriptor_weight > 0`` cannot be honoured.

    Raises:
        ConfigError: the teacher or the student has no descriptors of its own, or their sizes differ.
    """
    if weight <= 0:
        return
    for role, det in (("teacher", teacher), ("student", student)):
        if det.descriptor_dim == 0:
            raise ConfigError(
                f"loss.descriptor_weight={weight} needs descriptors, but the {role} ({type(det).__name__}) has none "
                "(descriptor_dim = 0): use a detector with its own descriptors (disk, aliked, xfeat, superpoint) or "
                "loss.descriptor_weight=0"
            )
    if not has_own_descriptors(teacher, student):
        raise ConfigError(
            f"loss.descriptor_weight={weight}: the teacher ({type(teacher).__name__}) has {teacher.descriptor_dim}-D "
            f"descriptors, the student ({type(student).__name__}) {student.descriptor_dim}-D; they must match"
        )


def descriptor_stride(detector: Detector, image_hw: tuple[int, int], descriptors: Tensor) -> int:
    """Image pixels per cell of ``descriptors`` ``(B,D,h,w)`` from :meth:`Detector.dense` on ``image_hw`` images."""
    m = detector.size_multiple
    padded_h = -(-image_hw[0] // m) * m
    return max(1, padded_h // descriptors.shape[-2])


@torch.no_grad()
def keypoint_cosines(
    teacher: Detector,
    student: Detector,
    teacher_logits: Tensor,
    teacher_desc: Tensor,
    student_desc: Tensor,
    mask: Tensor,
    k: int,
    nms: int = 0,
) -> tuple[Tensor, Tensor]:
    """Cosine between the student's and the teacher's descriptors at the teacher's top-``k`` unmasked keypoints.

    Each detector samples its own map with its own :meth:`~semavoid.detectors.Detector.describe`.

    Args:
        teacher_logits: ``(B,1,H,W)`` from ``teacher.dense``.
        teacher_desc, student_desc: the dense descriptors of ``teacher.dense`` / ``student.dense``.
        mask: bool ``(B,H,W)``; masked pixels hold no keypoint.
        k: keypoints per image; nms: odd NMS window (0 = none).

    Returns:
        cosines ``(B,K)`` float32 and ``valid`` bool ``(B,K)`` (False where fewer than ``K`` pixels qualified).
    """
    keypoints, scores = select_keypoints(teacher_logits, k, nms=nms, exclude=mask)
    t = teacher.describe(teacher_desc, keypoints)
    s = student.describe(student_desc, keypoints)
    return (t * s).sum(dim=-1).float(), torch.isfinite(scores)
