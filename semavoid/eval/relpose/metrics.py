"""The metrics of the relative-pose benchmark, from one row per pair (``err``, ``err_R``, ``err_t``, ``failed``).

Two accuracy families, named so that neither can be read as the other:

- ``acc@t``: the fraction of pairs whose error (max of the rotation and translation angles) is below ``t`` degrees.
  This is what the Misanthrope paper calls "mAA@t" in its IMC 2021 and Wild-SLAM tables (its numbers are
  inconsistent with a mean over thresholds).
- ``maa@t``: the mean average accuracy of IMC 2021 / SuperGlue, the mean of ``acc@1, acc@2, ..., acc@t``; only
  for integer ``t``.

With groups (IMC scenes, trajectory sequences) every key also comes per group (``acc@10/<scene>``) and over all
pairs (``acc@10/pooled``, the pairs-weighted combination of the groups).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .pose_errors import accuracy_at, mean_average_accuracy

__all__ = ["HEADLINES", "pose_summary", "relpose_metrics"]

# how the headline keys (no "/") combine groups: IMC averages the per-scene values, a SLAM table pools the pairs
HEADLINES = ("scene_mean", "pooled")


def _median(values: list[float]) -> float:
    # inf (failures) must count, so no nan-aware or finite-only median
    return float(np.median(values)) if values else float("nan")


def pose_summary(rows: Sequence[dict], thresholds: Sequence[float]) -> dict[str, float]:
    """``acc@t`` for each threshold, ``maa@t`` for each integer one, ``mre`` / ``mte`` (median rotation /
    translation errors, degrees, failures counted as ``inf``), ``pairs`` and ``failed`` over ``rows``."""
    errors = [r["err"] for r in rows]
    out = {f"acc@{t:g}": acc for t, acc in accuracy_at(errors, thresholds).items()}
    for t in thresholds:
        if float(t).is_integer() and t >= 1:
            out[f"maa@{t:g}"] = mean_average_accuracy(errors, int(t)) if errors else float("nan")
    out["mre"] = _median([r["err_R"] for r in rows])
    out["mte"] = _median([r["err_t"] for r in rows])
    out["pairs"] = float(len(rows))
    out["failed"] = float(sum(bool(r["failed"]) for r in rows))
    return out


def relpose_metrics(
    rows: Sequence[dict], thresholds: Sequence[float], grouped: bool = False, headline: str = "pooled"
) -> dict[str, float]:
    """The benchmark's metric keys.

    Args:
        rows: one dict per pair with ``err``, ``err_R``, ``err_t`` (degrees, ``inf`` when failed), ``failed`` and,
            when ``grouped``, ``scene`` (the IMC scene or the sequence).
        thresholds: degrees.
        grouped: also every key per group (``<key>/<scene>``) and the accuracies over all pairs (``.../pooled``).
        headline: what the keys without ``/`` hold for ``acc@`` / ``maa@`` when grouped: ``scene_mean`` (the mean of
            the per-group values, as IMC) or ``pooled`` (over all pairs). ``mre``, ``mte`` are always over all pairs.
    """
    if headline not in HEADLINES:
        raise ValueError(f"headline must be one of {HEADLINES}, got {headline!r}")
    metrics = pose_summary(rows, thresholds)
    if not grouped:
        return metrics
    groups = sorted({str(r["scene"]) for r in rows})
    per = {g: pose_summary([r for r in rows if str(r["scene"]) == g], thresholds) for g in groups}
    for g, values in per.items():
        metrics |= {f"{k}/{g}": v for k, v in values.items()}
    rates = [k for k in pose_summary([], thresholds) if k.startswith(("acc@", "maa@"))]
    for k in rates:
        metrics[f"{k}/pooled"] = metrics[k]
        if headline == "scene_mean":
            metrics[k] = float(np.mean([per[g][k] for g in groups]))
    return metrics
