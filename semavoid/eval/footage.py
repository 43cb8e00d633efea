"""Figures of a run on video footage: a teacher-vs-student keypoint animation of the held-out frames, and the
avoidance of both detectors on one photo with its class mask (the limit of a student trained on one scene).

``semavoid-footage run=RUN_DIR out=docs/`` (:mod:`semavoid.cli.footage`) draws them from ``RUN_DIR/student.pt``, the
run's teacher (:func:`run_teacher`) and the held-out frames that ``data=video`` wrote (:func:`held_out_frames`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from omegaconf import OmegaConf

from ..detectors import build_detector
from ..detectors.base import Detector
from ..errors import DataError, MissingResourceError
from ..keypoints import kept_fraction, on_mask_fraction, select_keypoints
from ..viz import draw_keypoints, overlay_grid

__all__ = ["comparison_frame", "write_animation", "photo_avoidance", "held_out_frames", "run_teacher", "photo_report"]

DEMO_TEACHER = {"name": "tiny_cnn", "width": 16, "weights": "demo-teacher"}


def _tensor(image: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(image).permute(2, 0, 1)[None].float() / 255.0


@torch.no_grad()
def comparison_frame(
    teacher: Detector, student: Detector, image: np.ndarray, mask: np.ndarray, k: int = 100, nms: int = 5
) -> np.ndarray:
    """RGB uint8 panel ``teacher | student`` of one ``(H,W,3)`` uint8 frame (H, W multiples of 8), the bool
    ``(H,W)`` mask tinted red, each detector's top-``k`` keypoints, titled with how many land on the mask."""
    x, m = _tensor(image), torch.from_numpy(mask)[None]
    tiles, titles = [], []
    for name, det, colour in (("teacher", teacher, (255, 255, 0)), ("student", student, (0, 255, 255))):
        kp, sc = select_keypoints(det(x), k, nms=nms)
        on, _ = on_mask_fraction(kp, sc, m)
        tiles.append(draw_keypoints(x[0], kp[0], mask, colour=colour, scale=1))
        titles.append(f"{name}: {100 * float(on[0]):.0f}% of top-{k} on people")
    return overlay_grid([tiles], titles=titles)


def write_animation(frames: Sequence[np.ndarray], path: str | Path, fps: float = 5.0) -> Path:
    """Write RGB uint8 frames (all one size) as ``.gif`` / ``.webp`` (OpenCV's animation encoder) or ``.mp4``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    bgr = [np.ascontiguousarray(f[..., ::-1]) for f in frames]
    if path.suffix.lower() == ".mp4":
        h, w = bgr[0].shape[:2]
        out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
        for f in bgr:
            out.write(f)
        out.release()
    else:
        anim = cv2.Animation()
        anim.frames, anim.durations = bgr, [int(round(1000 / fps))] * len(bgr)
        if not cv2.imwriteanimation(str(path), anim):
            raise DataError(f"OpenCV could not write the animation {path}")
    return path


@torch.no_grad()
def photo_avoidance(
    teacher: Detector, student: Detector, image: np.ndarray, mask: np.ndarray, ks: Sequence[int], nms: int = 5
) -> dict[str, float]:
    """On-mask fractions of teacher and student and ``kept`` for one ``(H,W,3)`` uint8 photo and its bool
    ``(H,W)`` class mask (H, W multiples of 8), at each budget in ``ks``."""
    x, m = _tensor(image), torch.from_numpy(mask)[None]
    t_kp, t_sc = select_keypoints(teacher(x), max(ks), nms=nms)
    s_kp, s_sc = select_keypoints(student(x), max(ks), nms=nms)
    out = {}
    for k in ks:
        out[f"teacher_on_mask@{k}"] = float(on_mask_fraction(t_kp[:, :k], t_sc[:, :k], m)[0][0])
        out[f"student_on_mask@{k}"] = float(on_mask_fraction(s_kp[:, :k], s_sc[:, :k], m)[0][0])
        out[f"kept@{k}"] = float(kept_fraction(t_kp[:, :k], t_sc[:, :k], s_kp[:, :k], s_sc[:, :k], m, 2.0)[0])
    return out


def held_out_frames(run: Path, every: int, width: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every ``every``-th held-out frame of a ``data=video`` run (``run/video_frames/test``) as ``(H,W,3)`` uint8 RGB
    with its bool ``(H,W)`` mask, resized to ``width`` (H rounded to a multiple of 8)."""
    root = run / "video_frames" / "test"
    names = sorted((root / "images").glob("*.png"))[::every]
    if not names:
        raise MissingResourceError(f"no held-out frames in {root / 'images'} (a data=video run writes them)")
    out = []
    for p in names:
        image = cv2.imread(str(p))[..., ::-1]
        mask = cv2.imread(str(root / "masks" / p.name), cv2.IMREAD_UNCHANGED) > 0
        h = int(round(image.shape[0] * width / image.shape[1] / 8)) * 8
        image = cv2.resize(image, (width, h), interpolation=cv2.INTER_AREA)
        mask = cv2.resize(mask.astype(np.uint8), (width, h), interpolation=cv2.INTER_NEAREST_EXACT).astype(bool)
        out.append((np.ascontiguousarray(image), mask))
    return out


def run_teacher(run: Path) -> Detector:
    """The teacher a run was trained with (the ``teacher`` section of ``run/.hydra/config.yaml``), in eval mode;
    the shipped demo teacher when the run has no Hydra config."""
    config = run / ".hydra" / "config.yaml"
    if not config.is_file():
        return build_detector(DEMO_TEACHER).eval()
    spec = OmegaConf.to_container(OmegaConf.load(config).teacher, resolve=True)
    return build_detector(spec).eval()


def photo_report(teacher: Detector, student: Detector, photo: Path, annotations: Path, out: Path) -> dict[str, Any]:
    """Avoidance on one photo with a COCO-format class mask, at its own size and with the shorter side at 256
    (the training scale); writes ``<out>/<photo stem>_keypoints.png``."""
    from ..masks.coco import CocoMaskSource

    source = CocoMaskSource(annotations, ["person"])
    record = next((r for r in source.records() if Path(r["name"]).name == photo.name), None)
    if record is None:
        raise DataError(f"{annotations} has no image named {photo.name}")
    image = cv2.imread(str(photo))
    if image is None:
        raise MissingResourceError(f"cannot read the photo {photo}")
    image, mask = np.ascontiguousarray(image[..., ::-1]), source(record)
    report = {"mask_fraction": float(mask.mean())}
    for side in (min(image.shape[:2]), 256):
        s = side / min(image.shape[:2])
        size = (int(round(image.shape[1] * s / 8)) * 8, int(round(image.shape[0] * s / 8)) * 8)
        im = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
        m = cv2.resize(mask.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST_EXACT).astype(bool)
        report[f"side_{side}"] = photo_avoidance(teacher, student, im, m, [16, 64, 256])
    fig = comparison_frame(teacher, student, im, m, 64)
    cv2.imwrite(str(out / f"{photo.stem}_keypoints.png"), fig[..., ::-1])
    return report
