"""The held-out summary of any two detectors: ``summary.json``, ``avoidance_curve.png`` and ``overlays.png``, measured
by ``trainer.test`` with :class:`~semavoid.callbacks.HeldOutSummary`, as at the end of a training."""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import lightning as L
import torch
from torch import Tensor, nn

from ...callbacks.held_out import HeldOutSummary, format_summary, run_held_out
from ...distill.student import held_out_outputs

__all__ = ["write_summary", "format_summary"]


class _Pair(L.LightningModule):
    """A teacher and a student with the distillation module's ``test_step`` (no KL, no training)."""

    def __init__(self, teacher: nn.Module, student: nn.Module) -> None:
        super().__init__()
        self.teacher, self.student = teacher, student

    def test_step(self, batch: dict, batch_idx: int) -> dict[str, Tensor]:
        return held_out_outputs(self.teacher, self.student, batch)


def write_summary(
    out_dir: str | Path,
    teacher: nn.Module,
    student: nn.Module,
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
    """Measure teacher and student on held-out batches ``{"image" (B,3,H,W), "mask" (B,H,W)}`` and write the three
    summary files into ``out_dir``.

    ``summary.json`` holds ``k``, ``teacher_on_mask``, ``student_on_mask``, ``kept_unmasked`` and ``reduction``
    (teacher/student on-mask ratio) at ``k``, ``avoid``, the number of images, the whole curve over ``ks`` and
    ``extra``.

    Returns:
        the summary dictionary.

    Raises:
        DataError: ``batches`` is empty.
    """
    out = Path(out_dir)
    callback = HeldOutSummary(out, ks, k, nms=nms, border=border, radius=radius, avoid=avoid)
    figures = run_held_out(_Pair(teacher, student), batches, callback, device=device, max_batches=max_batches)
    summary = figures | (extra or {})
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary
