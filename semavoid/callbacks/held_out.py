"""The held-out summary as a Lightning test: ``trainer.test`` with :class:`HeldOutSummary` measures the teacher's
and the student's top-k keypoints on the test split with the validation's metric
(:class:`~semavoid.metrics.AvoidanceMetric` over :func:`~semavoid.metrics.avoidance_batch_stats`) and draws
``avoidance_curve.png`` and ``overlays.png`` from the logits the ``test_step`` computed."""

from __future__ import annotations

import logging
import math
import warnings
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import cv2
import lightning as L
import torch
from torch import Tensor

from ..errors import DataError
from ..metrics import AvoidanceMetric, avoidance_batch_stats, avoidance_keys
from ..viz import write_line_plot
from .overlays import render_overlays

__all__ = ["HeldOutSummary", "run_held_out", "format_summary"]

_OVERLAY_ROWS = 4  # images drawn in overlays.png


def _clean(v: float) -> float | None:
    return None if not math.isfinite(v) else round(float(v), 6)


class HeldOutSummary(L.Callback):
    """Accumulates the test split's avoidance statistics and writes the curve and the overlays into ``out_dir``.

    Reads the ``teacher_logits``, ``student_logits`` ``(B,1,H,W)`` and ``mask`` ``(B,H,W)`` that a ``test_step``
    returns (:meth:`~semavoid.distill.DistillationModule.test_step`). After the test, :attr:`figures` holds the
    headline figures at ``k`` and the curve over ``ks`` (the keys of ``summary.json``), None when no batch came.

    Args:
        out_dir: where ``avoidance_curve.png`` and ``overlays.png`` go.
        ks: budgets of the curve (``k`` is added).
        k: the headline budget.
        nms, border, radius: keypoint selection and the ``kept`` radius, as in validation.
        avoid: the avoided classes, for the figures' titles and ``summary.json``.
    """

    def __init__(
        self,
        out_dir: str | Path,
        ks: Sequence[int],
        k: int,
        *,
        nms: int = 5,
        border: int = 0,
        radius: float = 2.0,
        avoid: Sequence[str] = (),
    ) -> None:
        self.out_dir, self.k = Path(out_dir), int(k)
        self.ks = sorted({int(x) for x in ks} | {self.k})
        self.nms, self.border, self.radius, self.avoid = int(nms), int(border), float(radius), list(avoid)
        # this process's batches only: the summary runs in one process, where a gather would wait for the others
        self.metric = AvoidanceMetric(avoidance_keys(self.ks), sync_on_compute=False)
        self.images = 0
        self.first: dict[str, Tensor] | None = None
        self.figures: dict[str, Any] | None = None

    def on_test_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self.metric = self.metric.to(pl_module.device)
        self.metric.reset()
        self.images, self.first, self.figures = 0, None, None

    def on_test_batch_end(
        self,
        trainer: L.Trainer,
        pl_module: L.LightningModule,
        outputs: Any,
        batch: Any,
        batch_idx: int,
        dataloader_idx: int = 0,
    ) -> None:
        t, s, mask = outputs["teacher_logits"], outputs["student_logits"], outputs["mask"]
        options = {"nms": self.nms, "border": self.border, "radius": self.radius}
        self.metric.update(avoidance_batch_stats(s, mask, self.ks, teacher_logits=t, **options))
        self.images += int(s.shape[0])
        if self.first is None:  # the overlays are drawn from these logits: no second pass of either network
            n = _OVERLAY_ROWS
            self.first = {"image": batch["image"][:n].cpu(), "mask": mask[:n].cpu()}
            self.first |= {"teacher": t[:n].detach().cpu(), "student": s[:n].detach().cpu()}

    def on_test_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if self.first is None:
            return
        means = self.metric.compute()
        stats = dict(zip(means, torch.stack(list(means.values())).tolist()))
        self.figures = self._figures(stats)
        for name in ("teacher_on_mask", "student_on_mask", "kept"):
            pl_module.log(f"test/{name}@{self.k}", means[f"{name}@{self.k}"].float())
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._write_curve(stats)
        first = self.first
        fig = render_overlays(
            first["image"], first["mask"], first["teacher"], first["student"], self.k, self.nms, _OVERLAY_ROWS
        )
        cv2.imwrite(str(self.out_dir / "overlays.png"), fig[..., ::-1])

    def _figures(self, stats: dict[str, float]) -> dict[str, Any]:
        """The headline figures at ``k`` and the whole curve over ``ks`` (non-finite values as None)."""
        k = self.k
        t_on, s_on = stats[f"teacher_on_mask@{k}"], stats[f"student_on_mask@{k}"]
        return {
            "k": k,
            "teacher_on_mask": _clean(t_on),
            "student_on_mask": _clean(s_on),
            "kept_unmasked": _clean(stats[f"kept@{k}"]),
            # None both when the student has no keypoint on the class (infinite reduction) and when undefined
            "reduction": _clean(t_on / s_on) if s_on > 0 else None,
            "avoid": self.avoid,
            "num_images": self.images,
            "nms": self.nms,
            "kept_radius": self.radius,
            "curve": {
                f"{name}@{kk}": _clean(stats[f"{name}@{kk}"])
                for kk in self.ks
                for name in ("teacher_on_mask", "student_on_mask", "kept")
            },
        }

    def _write_curve(self, stats: dict[str, float]) -> None:
        """The teacher's and the student's on-mask fraction against ``k``, as a PNG."""
        ks = self.ks
        write_line_plot(
            self.out_dir / "avoidance_curve.png",
            {
                "teacher": (ks, [stats[f"teacher_on_mask@{kk}"] for kk in ks]),
                "student": (ks, [stats[f"student_on_mask@{kk}"] for kk in ks]),
            },
            title=f"keypoints on {'+'.join(self.avoid) or 'mask'} (held-out, {self.images} images)",
            xlabel="keypoints per image (k)",
            ylabel="keypoints on mask",
            percent_y=True,
        )


class _OneLoader:
    """An iterable of batches as one loader (Lightning reads a list as a list of loaders)."""

    def __init__(self, batches: Iterable[dict]) -> None:
        self.batches = batches

    def __iter__(self) -> Iterator[dict]:
        return iter(self.batches)


def run_held_out(
    module: L.LightningModule,
    batches: Iterable[dict],
    summary: HeldOutSummary,
    *,
    device: str | torch.device = "cpu",
    ckpt_path: str | None = None,
    max_batches: int | None = None,
    logger: Any = False,
) -> dict[str, Any]:
    """``trainer.test`` of ``module`` (its ``test_step``) on ``batches`` in this process alone, with ``summary``.

    A Trainer of one device, as Lightning advises for exact figures: a DDP test would pad the split with repeated
    images. ``ckpt_path`` loads that checkpoint first (read with ``weights_only=True``).

    Returns:
        :attr:`HeldOutSummary.figures`.

    Raises:
        DataError: no batch was measured (an empty test split).
    """
    device = torch.device(device)
    on_cuda = device.type == "cuda"
    quiet = logging.getLogger("lightning.pytorch.utilities.rank_zero")  # "GPU available: ..." once was enough
    level = quiet.level
    quiet.setLevel(logging.WARNING)
    try:
        tester = L.Trainer(
            accelerator="cuda" if on_cuda else "cpu",
            devices=[device.index or 0] if on_cuda else 1,
            logger=logger,
            callbacks=[summary],
            limit_test_batches=max_batches if max_batches is not None else 1.0,
            enable_checkpointing=False,
            enable_model_summary=False,
        )
    finally:
        quiet.setLevel(level)
    loader = batches if isinstance(batches, torch.utils.data.DataLoader) else _OneLoader(batches)
    with warnings.catch_warnings():  # the tester restores weights only: the fit's callbacks are not needed
        warnings.filterwarnings("ignore", message=r".*callbacks used to create the checkpoint.*")
        tester.test(module, dataloaders=loader, ckpt_path=ckpt_path, verbose=False, weights_only=True)
    if summary.figures is None:
        raise DataError("the held-out summary got no batch: the test split is empty")
    return summary.figures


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
