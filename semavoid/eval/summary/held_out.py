"""The held-out summary written at the end of a training: summary.json, avoidance_curve.png, overlays.png."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import cv2
import torch
from torch import Tensor

from ...callbacks.overlays import render_overlays
from ...detectors.base import Detector
from ...errors import DataError
from ...viz import write_line_plot
from ..avoidance.rates import evaluate_avoidance

__all__ = ["write_summary", "format_summary"]

_OVERLAY_ROWS = 4  # images drawn in overlays.png


def _clean(v: float) -> float | None:
    return None if not math.isfinite(v) else round(float(v), 6)


def _measure(
    teacher: Detector,
    student: Detector,
    batches: Iterable[dict],
    ks: Sequence[int],
    *,
    nms: int,
    border: int,
    radius: float,
    device: str | torch.device,
    max_batches: int | None,
) -> tuple[dict[str, float], dict[str, Tensor] | None, int]:
    """Avoidance statistics of teacher and student over at most ``max_batches`` batches.

    Returns:
        ``{key: mean}`` of :func:`evaluate_avoidance`; the first :data:`_OVERLAY_ROWS` images of the first batch
        with the logits computed for them, on the CPU (``image`` ``(n,3,H,W)``, ``mask`` ``(n,H,W)``, ``teacher``
        and ``student`` ``(n,1,H,W)``; None without batches); the number of images measured.
    """
    seen: dict[str, Any] = {"first": None, "images": 0}

    def stream() -> Iterable[dict]:  # streamed, not kept: a COCO val split does not fit in memory
        for i, batch in enumerate(batches):
            if max_batches is not None and i >= max_batches:
                return
            seen["images"] += int(batch["image"].shape[0])
            yield batch

    def keep_first(batch: dict, t: Tensor | None, s: Tensor) -> None:
        if seen["first"] is None and t is not None:
            n = _OVERLAY_ROWS
            seen["first"] = {"image": batch["image"][:n].cpu(), "mask": batch["mask"][:n].cpu()}
            seen["first"] |= {"teacher": t[:n].detach().cpu(), "student": s[:n].detach().cpu()}

    options = {"nms": nms, "border": border, "radius": radius, "device": device}
    stats = evaluate_avoidance(student, stream(), ks, teacher=teacher, on_batch=keep_first, **options)
    return stats, seen["first"], seen["images"]


def _summary_figures(
    stats: dict[str, float], ks: list[int], k: int, avoid: Sequence[str], num_images: int, nms: int, radius: float
) -> dict[str, Any]:
    """The headline figures at ``k`` and the whole curve over ``ks`` (non-finite values as None)."""
    t_on, s_on = stats[f"teacher_on_mask@{k}"], stats[f"student_on_mask@{k}"]
    return {
        "k": int(k),
        "teacher_on_mask": _clean(t_on),
        "student_on_mask": _clean(s_on),
        "kept_unmasked": _clean(stats[f"kept@{k}"]),
        # None both when the student has no keypoint on the class (infinite reduction) and when undefined
        "reduction": _clean(t_on / s_on) if s_on > 0 else None,
        "avoid": list(avoid),
        "num_images": num_images,
        "nms": int(nms),
        "kept_radius": float(radius),
        "curve": {
            f"{name}@{kk}": _clean(stats[f"{name}@{kk}"])
            for kk in ks
            for name in ("teacher_on_mask", "student_on_mask", "kept")
        },
    }


def _write_curve(path: Path, stats: dict[str, float], ks: list[int], avoid: Sequence[str], num_images: int) -> None:
    """The teacher's and the student's on-mask fraction against ``k``, as a PNG."""
    write_line_plot(
        path,
        {
            "teacher": (ks, [stats[f"teacher_on_mask@{kk}"] for kk in ks]),
            "student": (ks, [stats[f"student_on_mask@{kk}"] for kk in ks]),
        },
        title=f"keypoints on {'+'.join(avoid) or 'mask'} (held-out, {num_images} images)",
        xlabel="keypoints per image (k)",
        ylabel="keypoints on mask",
        percent_y=True,
    )


def _write_overlays(path: Path, first: dict[str, Tensor], k: int, nms: int) -> None:
    """Teacher | student top-``k`` keypoints on the images kept by :func:`_measure`, as a PNG."""
    fig = render_overlays(first["image"], first["mask"], first["teacher"], first["student"], k, nms, _OVERLAY_ROWS)
    cv2.imwrite(str(path), fig[..., ::-1])


def write_summary(
    out_dir: str | Path,
    teacher: Detector,
    student: Detector,
    batches: Iterable[dict],
    *,
    avoid: Sequence[str],
    ks: Sequence[int],
    k: int,
    nms: int = 5,
    border: int = 0,
    radius: float = 2.0,
    device: str | torch.device = "cpu",
    max_batches: int | None = None,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Measure teacher and student on held-out batches and write the three summary files into ``out_dir``.

    ``summary.json`` holds ``k``, ``teacher_on_mask``, ``student_on_mask``, ``kept_unmasked`` and ``reduction``
    (teacher/student on-mask ratio) at ``k``, ``avoid``, the number of images, and the whole curve over ``ks``.

    Returns:
        the summary dictionary.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ks = sorted({int(x) for x in ks} | {int(k)})
    teacher, student = teacher.eval().to(device), student.eval().to(device)
    stats, first, num_images = _measure(
        teacher, student, batches, ks, nms=nms, border=border, radius=radius, device=device, max_batches=max_batches
    )
    summary = _summary_figures(stats, ks, k, avoid, num_images, nms, radius) | (extra or {})
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    _write_curve(out / "avoidance_curve.png", stats, ks, avoid, summary["num_images"])
    if first is None:
        raise DataError("the held-out summary got no batch: the test split is empty")
    _write_overlays(out / "overlays.png", first, k, nms)
    return summary


def format_summary(summary: dict[str, Any]) -> str:
    """One readable block of the headline figures."""

    def pct(v: float | None) -> str:
        return "n/a" if v is None else f"{100 * v:.3g}%"

    red = summary.get("reduction")
    infinite = red is None and summary.get("student_on_mask") == 0 and bool(summary.get("teacher_on_mask"))
    return (
        f"held-out summary ({summary['num_images']} images, avoid={summary['avoid']}, k={summary['k']}):\n"
        f"  teacher on mask : {pct(summary['teacher_on_mask'])}\n"
        f"  student on mask : {pct(summary['student_on_mask'])}"
        f"  (reduction {f'{red:.1f}x' if red is not None else 'inf' if infinite else 'n/a'})\n"
        f"  kept (teacher's unmasked keypoints reproduced within {summary.get('kept_radius', 2.0):g} px): "
        f"{pct(summary['kept_unmasked'])}"
    )
