"""The ``avoidance`` benchmark (Fig. 2 of the paper): how many of a method's top-k keypoints land on a class.

For every kept image the method extracts ``max(ks)`` keypoints once (features are sorted, so the top-k of every
smaller budget is a prefix); ``k`` is clipped to the image's pixel count. A keypoint is on the class when the
exact (undilated) mask is set at its nearest pixel. Per image: ``on_mask@k`` = fraction of the returned top-k on
the class, ``count_on_mask@k`` = their number, ``keypoints@k`` = how many the method returned. Reported values
are means over images. A method may return fewer than k (an NMS leaves too few local maxima on a large budget,
SIFT finds too few extrema, ``+SN`` runs out of allowed pixels): ``info.json``'s ``fewer_than_k`` then lists, per
such budget, how many images fell short and the fewest keypoints returned, and a warning is logged, so an on-mask
rate over fewer points is never mistaken for one at the full budget.

"On the class" is the definition of ``val/student_on_mask@k`` and of the training summary
(:func:`semavoid.metrics.on_mask_stats`, i.e. :func:`semavoid.keypoints.on_mask_fraction`); the protocol differs in
its parameters, which ``info.json``'s ``protocol`` states: the paper's Fig. 2 measures each method as it is published
(its own keypoint selection, e.g. a 3x3 NMS for a semavoid detector, on 8-bit images) at large budgets over the
images that show the class (``min_fraction``); the training summary checks the student's logits against the
teacher's (top-k after ``metrics.nms``) over every held-out image.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import ConfigError, DataError, MissingResourceError
from ...io.images import file_source, load_rgb
from ...metrics import on_mask_stats
from ..core.cache import FeatureCache
from ..core.registry import BenchmarkResult, register_benchmark
from .data import coco_records, synthetic_records, voc_records

log = logging.getLogger("semavoid.eval")

__all__ = ["AvoidanceConfig", "run_avoidance", "on_mask_stats", "shortfalls"]


@dataclass
class AvoidanceConfig:
    source: str = "voc"
    root: str = ""
    annotations: str = ""
    classes: list[str] = field(default_factory=lambda: ["person"])
    min_fraction: float = 0.01
    ks: list[int] = field(default_factory=lambda: [1000, 2000, 5000, 10000, 20000])
    max_images: int | None = None
    num_images: int = 128
    seed: int = 0
    size: int = 128
    max_keypoints: int = 20000


def shortfalls(rows: list[dict], ks: list[int]) -> dict[str, dict[str, int]]:
    """Budgets at which some image got fewer keypoints than asked (``k`` clipped to its pixel count).

    Args:
        rows: per-image rows with ``keypoints@k`` and ``budget@k`` (the clipped k).
        ks: the budgets.

    Returns:
        ``{str(k): {"images": n short, "of": n images, "min_keypoints": fewest returned}}`` for short budgets only.
    """
    out = {}
    for k in ks:
        got = [(r[f"keypoints@{k}"], r[f"budget@{k}"]) for r in rows]
        short = [n for n, want in got if n < want]
        if short:
            out[str(k)] = {"images": len(short), "of": len(got), "min_keypoints": int(min(short))}
    return out


def _protocol(extractor: Any, conf: AvoidanceConfig, ks: list[int]) -> dict[str, Any]:
    """The parameters of these on-mask rates beside those of ``val/*_on_mask@k`` and ``summary.json`` (same
    definition: :func:`~semavoid.metrics.on_mask_stats`)."""
    method = getattr(extractor, "method", extractor)  # under a +SN filter, the filtered method
    selection = {n: getattr(method, n) for n in ("selection", "nms", "border") if hasattr(method, n)}
    return {
        "on_mask": "fraction of the returned top-k whose nearest pixel is on the exact class mask",
        "keypoints": {"by": "the feature method's own top-k", **selection},
        "ks": ks,
        "images": f"8-bit images with >= {conf.min_fraction:g} of {'+'.join(conf.classes)} pixels",
        "training_summary": "top-k of the logits after metrics.nms (5x5 by default), metrics.ks, every held-out "
        "image as the data module gives it, plus kept@k; see docs/evaluation.md",
    }


def _records(conf: AvoidanceConfig) -> tuple[list[dict], int]:
    if not 0.0 <= conf.min_fraction <= 1.0:
        raise ConfigError(f"benchmark.min_fraction must be in [0, 1], got {conf.min_fraction}")
    if conf.source == "voc":
        return voc_records(conf.root, conf.classes, conf.min_fraction)
    if conf.source == "coco":
        return coco_records(conf.root, conf.annotations, conf.classes, conf.min_fraction)
    if conf.source == "synthetic":
        return synthetic_records(conf.classes, conf.min_fraction, conf.num_images, conf.seed, conf.size)
    raise ConfigError(f"benchmark.source must be voc, coco or synthetic, got {conf.source!r}")


@register_benchmark(
    "avoidance",
    AvoidanceConfig,
    x_label="keypoints k",
    lower_is_better=("on_mask", "count_on_mask"),
    table_keys=("on_mask@",),
    log_x=True,
)
def run_avoidance(cache: FeatureCache, conf: AvoidanceConfig, out_dir: Path) -> BenchmarkResult:
    """``on_mask@k``, ``count_on_mask@k`` and ``keypoints@k`` (means over the kept images) for every k."""
    ks = sorted({int(k) for k in conf.ks})
    if not ks or ks[0] < 1:
        raise ConfigError(f"benchmark.ks must be positive budgets, got {conf.ks}")
    budget = cache.extractor.max_keypoints
    if budget < ks[-1]:
        raise ConfigError(
            f"the feature method extracts at most {budget} keypoints but benchmark.ks goes up to {ks[-1]}; "
            f"set benchmark.max_keypoints={ks[-1]} (or features.max_keypoints={ks[-1]} for a single method)"
        )
    records, seen = _records(conf)
    if conf.max_images is not None:
        records = records[: conf.max_images]
    if not records:
        raise DataError(
            f"no image of the {conf.source} data has >= {conf.min_fraction:.0%} of {'+'.join(conf.classes)} pixels"
        )
    log.info("avoidance: %d of %d images have >= %g %s pixels", len(records), seen, conf.min_fraction, conf.classes)
    rows, skipped = [], []
    for rec in records:
        load = rec["render"] if "render" in rec else (lambda p=rec["path"]: load_rgb(p))
        source = rec.get("source") or file_source(rec["path"])
        mask = rec["mask"]
        try:
            feats = cache.get(rec["name"], load, {"mask": mask, "source": source})
            if cache.image_size(rec["name"]) not in (None, (mask.shape[1], mask.shape[0])):
                raise DataError(
                    f"its mask is {mask.shape[1]}x{mask.shape[0]}, the image {cache.image_size(rec['name'])}"
                )
        except (DataError, MissingResourceError) as exc:  # counted and reported, like a bad image in training
            log.warning("avoidance: skipping %s: %s", rec["name"], exc)
            skipped.append(rec["name"])
            continue
        row: dict = {"image": rec["name"], "class_fraction": float(mask.mean())}
        for k in ks:
            top = feats.top(min(k, mask.size))
            row[f"on_mask@{k}"], row[f"count_on_mask@{k}"] = on_mask_stats(top.keypoints, mask)
            row[f"keypoints@{k}"], row[f"budget@{k}"] = len(top), min(k, mask.size)
        rows.append(row)
    metrics: dict[str, float] = {}
    for k in ks:
        for key in (f"on_mask@{k}", f"count_on_mask@{k}", f"keypoints@{k}"):
            vals = np.array([r[key] for r in rows], float)
            metrics[key] = float(np.nanmean(vals)) if np.isfinite(vals).any() else float("nan")
    if not rows:
        raise DataError(f"none of the {len(records)} selected images could be read (e.g. {skipped[:3]})")
    metrics["images"] = float(len(rows))
    metrics["images_skipped"] = float(len(skipped))
    curves = {
        "on_mask": (ks, [metrics[f"on_mask@{k}"] for k in ks]),
        "count_on_mask": (ks, [metrics[f"count_on_mask@{k}"] for k in ks]),
    }
    short = shortfalls(rows, ks)
    if short:
        log.warning("avoidance: the method returned fewer than k keypoints at k = %s (see info.json)", ", ".join(short))
    info = {"images_seen": seen, "images_evaluated": len(rows), "skipped": skipped, "fewer_than_k": short}
    info["protocol"] = _protocol(cache.extractor, conf, ks)
    return BenchmarkResult(metrics, rows, curves, info)
