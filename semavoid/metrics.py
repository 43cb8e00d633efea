"""Training and evaluation metrics, accumulated on the device and summed across processes (torchmetrics).

Below the callbacks, the distillation module and the evaluation in the package layers (it needs only
:mod:`semavoid.keypoints`), so each of them accumulates here and none imports another for it:

* :func:`avoidance_batch_stats`: per-image on-mask fractions of the top-k keypoints and the ``kept`` fraction;
* :func:`on_mask_stats`: the same on-mask fraction of one image's keypoints given as numpy arrays (the avoidance
  benchmark's features);
* :class:`AvoidanceMetric`: their NaN-aware means over a validation or evaluation set;
* :class:`MaskedKLMean`: the validation KL, a mean over the images that have a target.

Both compute the fractions with :func:`~semavoid.keypoints.on_mask_fraction` and
:func:`~semavoid.keypoints.kept_fraction`, so validation, the held-out summary and the avoidance benchmark share one
definition of "on the mask"; what differs between them (keypoint selection, budgets, images) are their parameters
(docs/evaluation.md, "Measured on the demo's data").

``update`` never copies to the host; ``compute`` gathers the sums of every process once (``dist_reduce_fx="sum"``).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor
from torchmetrics import Metric

from .keypoints import kept_fraction, on_mask_fraction, select_keypoints

__all__ = [
    "AvoidanceMetric",
    "MaskedKLMean",
    "avoidance_batch_stats",
    "avoidance_keys",
    "compute_on_every_process",
    "on_mask_stats",
]


def avoidance_keys(ks: Sequence[int], *, teacher: bool = True) -> list[str]:
    """The statistic names :func:`avoidance_batch_stats` returns, in its order.

    Args:
        ks: budgets.
        teacher: include ``teacher_on_mask@k``, ``teacher_count@k`` and ``kept@k``.
    """
    names = ["student_on_mask", "student_count"] + (["teacher_on_mask", "teacher_count", "kept"] if teacher else [])
    return [f"{n}@{int(k)}" for k in ks for n in names]


def avoidance_batch_stats(
    student_logits: Tensor,
    mask: Tensor,
    ks: Sequence[int],
    *,
    teacher_logits: Tensor | None = None,
    nms: int = 0,
    border: int = 0,
    radius: float = 2.0,
) -> dict[str, Tensor]:
    """Per-image avoidance statistics of one batch.

    Args:
        student_logits: ``(B,1,H,W)`` maps of the detector under test.
        mask: bool ``(B,H,W)`` exact class masks.
        ks: budgets.
        teacher_logits: optional ``(B,1,H,W)``; adds ``teacher_on_mask@k`` and ``kept@k``.
        nms, border: keypoint selection (see :func:`~semavoid.keypoints.select_keypoints`).
        radius: for ``kept@k``.

    Returns:
        ``{"student_on_mask@k": (B,), "student_count@k": (B,), ["teacher_on_mask@k", "teacher_count@k",
        "kept@k"]}`` in the order of :func:`avoidance_keys`; NaN entries (images without a valid keypoint) are
        skipped when averaged.
    """
    out: dict[str, Tensor] = {}
    # top-k is sorted, so one selection at the largest budget serves every smaller one by its prefix
    kmax = max(int(k) for k in ks)
    s_kp, s_sc = select_keypoints(student_logits, kmax, nms=nms, border=border)
    if teacher_logits is not None:
        t_kp, t_sc = select_keypoints(teacher_logits, kmax, nms=nms, border=border)
    for k in (int(k) for k in ks):
        out[f"student_on_mask@{k}"], out[f"student_count@{k}"] = on_mask_fraction(s_kp[:, :k], s_sc[:, :k], mask)
        if teacher_logits is not None:
            out[f"teacher_on_mask@{k}"], out[f"teacher_count@{k}"] = on_mask_fraction(t_kp[:, :k], t_sc[:, :k], mask)
            out[f"kept@{k}"] = kept_fraction(t_kp[:, :k], t_sc[:, :k], s_kp[:, :k], s_sc[:, :k], mask, radius)
    return out


def on_mask_stats(keypoints: np.ndarray, mask: np.ndarray) -> tuple[float, int]:
    """Fraction and number of one image's keypoints whose nearest pixel is set in ``mask``.

    :func:`~semavoid.keypoints.on_mask_fraction` for numpy arrays, in float64 (the exact ratio).

    Args:
        keypoints: ``(N,2)`` x,y pixels, all valid (e.g. a feature method's top-k).
        mask: bool ``(H,W)``.

    Returns:
        ``(fraction, count)``; the fraction is NaN when there are no keypoints.
    """
    kp = torch.from_numpy(np.asarray(keypoints, dtype=np.float64).reshape(1, -1, 2))
    m = torch.from_numpy(np.ascontiguousarray(mask, dtype=bool))[None]
    frac, count = on_mask_fraction(kp, torch.zeros(kp.shape[:2], dtype=torch.float64), m)
    return float(frac[0]), int(count[0])


def compute_on_every_process(metric: Metric) -> Any:
    """``metric.compute()``, quiet on a process that got no batch.

    Every process must call ``compute`` (it all-gathers the states), also one whose share of a small validation set
    was empty; torchmetrics warns there that ``compute`` came before ``update``, and the zero states are right.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r".*was called before the ``update`` method.*")
        return metric.compute()


class AvoidanceMetric(Metric):
    """NaN-aware means of per-image statistics (as :func:`avoidance_batch_stats` returns them) over many batches.

    The keys are fixed at construction, so every process holds the same states and reduces them together, also a
    process without a batch. ``compute`` returns ``{key: 0-dim float64 tensor}`` in the order of ``keys``: the mean
    over the images where the value was finite, NaN where there was none.

    Args:
        keys: the statistics to track, e.g. ``avoidance_keys(ks)``; a batch may lack some of them.
        **kwargs: torchmetrics options (e.g. ``sync_on_compute=False`` for a single process inside a DDP run).
    """

    full_state_update = False
    is_differentiable = False
    higher_is_better = None

    def __init__(self, keys: Sequence[str], **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.keys = list(keys)
        if not self.keys or len(set(self.keys)) != len(self.keys):
            raise ValueError(f"AvoidanceMetric needs distinct keys, got {self.keys}")
        self.add_state("sums", torch.zeros(len(self.keys), dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("counts", torch.zeros(len(self.keys), dtype=torch.float64), dist_reduce_fx="sum")

    def update(self, stats: Mapping[str, Tensor]) -> None:
        """Add the per-image ``(B,)`` values of one batch."""
        if unknown := set(stats) - set(self.keys):
            raise KeyError(f"statistics {sorted(unknown)} are not tracked (keys: {self.keys})")
        if not stats:
            return
        ref = next(iter(stats.values())).detach().float()
        missing = torch.full_like(ref, float("nan"))
        # one (keys, B) stack instead of an indexed add per key: no index tensor to copy to the device
        values = torch.stack([stats[k].detach().float() if k in stats else missing for k in self.keys])
        ok = torch.isfinite(values)
        self.sums += torch.where(ok, values, torch.zeros_like(values)).sum(dim=1).double()
        self.counts += ok.sum(dim=1).double()

    def compute(self) -> dict[str, Tensor]:
        """Means over all processes' images (NaN for a key without a finite value)."""
        means = torch.where(self.counts > 0, self.sums / self.counts.clamp_min(1), torch.nan)
        return {k: means[i] for i, k in enumerate(self.keys)}


class MaskedKLMean(Metric):
    """Mean of per-image KL values over the images that have a target (``valid``), summed across processes.

    ``compute`` returns a 0-dim float64 tensor, NaN when no image had a target.
    """

    full_state_update = False
    is_differentiable = False
    higher_is_better = False

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.add_state("kl_sum", torch.zeros((), dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("images", torch.zeros((), dtype=torch.float64), dist_reduce_fx="sum")

    def update(self, kl: Tensor, valid: Tensor) -> None:
        """Add ``kl`` ``(B,)`` of the images where the bool ``valid`` ``(B,)`` is True."""
        kl = kl.detach().float()
        self.kl_sum += torch.where(valid, kl, torch.zeros_like(kl)).sum().double()
        self.images += valid.sum().double()

    def compute(self) -> Tensor:
        """The mean KL over all processes' valid images."""
        return torch.where(self.images > 0, self.kl_sum / self.images.clamp_min(1), torch.nan)
