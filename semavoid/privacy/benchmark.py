"""The ``privacy`` benchmark (a plug-in of ``semavoid-eval``, registered through the ``semavoid.benchmarks`` entry
point): train an inversion attack on a feature method's features, then measure how much of
the avoided class it reconstructs on images it never saw (inside vs outside the class masks)."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import torch

from ..errors import ConfigError, DataError
from ..eval.core.cache import FeatureCache
from ..eval.core.registry import BenchmarkResult, register_benchmark
from ..features import GroundTruthMasker
from .attack import attack_key, train_attack
from .config import PrivacyConfig, ProbeConfig
from .data import check_disjoint, folder_split, synthetic_split
from .fixed_attacker import check_channels, fixed_attack, fixed_budgets
from .inversion import AttackSample, InversionModule, SparseFeatureDataset
from .metrics import feature_leakage, masked_fidelity
from .perceptual import PerceptualLoss
from .probes import YoloPersons, check_probes
from .prw import PRW, read_prw
from .reid_probe import ReidProbe, prw_split
from .report import describe, run_probes, write_report
from .sparse import budget

log = logging.getLogger("semavoid.eval")

__all__ = ["PrivacyConfig", "run_privacy"]

PER_IMAGE = ("psnr_in", "psnr_out", "ssim_in", "ssim_out", "mae_in", "mae_out", "error_ratio")


def _records(conf: PrivacyConfig, prw: PRW | None) -> tuple[list[dict], list[dict]]:
    if conf.source == "synthetic":
        attack = synthetic_split("train", conf.num_attack, conf.seed, conf.size, conf.classes)
        return attack, synthetic_split("test", conf.num_audit, conf.seed, conf.size, conf.classes)
    if conf.source == "folder":
        if not (conf.attack_images and conf.audit_images and conf.audit_masks):
            raise ConfigError("source=folder needs benchmark.attack_images, audit_images and audit_masks")
        attack = folder_split(conf.attack_images, conf.size)
        audit = folder_split(conf.audit_images, conf.size, conf.audit_masks, conf.mask_values, conf.classes)
        check_disjoint(attack, audit)
        return attack, audit
    if conf.source == "prw" and prw is not None:
        if not conf.attack_images:
            raise ConfigError("source=prw needs benchmark.attack_images (photos the attacker trains on, not PRW's)")
        attack = folder_split(conf.attack_images, conf.size)
        audit = prw_split(prw, conf.num_audit, conf.size, conf.reid.min_visible, conf.prw_full_frames)
        check_disjoint(attack, audit)
        return attack, audit
    raise ConfigError(f"benchmark.source must be synthetic, folder or prw, got {conf.source!r}")


def _samples(cache: FeatureCache, records: list[dict], fraction: float) -> list[AttackSample]:
    out = []
    for r in records:
        feats = cache.get(r["name"], lambda r=r: r["image"], {"source": r["source"], "mask": r["mask"]})
        k = budget(r["image"].shape[0], r["image"].shape[1], fraction)
        out.append(AttackSample(r["name"], feats.top(k), r["image"], r["mask"]))
    return out


def _check_keypoint_budget(conf: PrivacyConfig, max_keypoints: int, records: list[dict]) -> None:
    """The extractor keeps enough keypoints for the largest budget on the largest image (``size`` x ``size``, or a
    PRW full frame's native pixels)."""
    pixels = max([conf.size * conf.size] + [r["image"].shape[0] * r["image"].shape[1] for r in records])
    need = max(budget(pixels, 1, f) for f in conf.budgets.values())
    if max_keypoints < need:
        raise ConfigError(f"the largest budget needs {need} keypoints: set benchmark.max_keypoints={need}")


def _read_prw(conf: PrivacyConfig) -> PRW | None:
    """PRW (its gallery and ``num_audit`` query frames) for ``source=prw``, else None."""
    if conf.source != "prw":
        return None
    if not conf.prw_root:
        raise ConfigError("source=prw needs benchmark.prw_root=<the PRW folder>")
    return read_prw(conf.prw_root, conf.reid.max_gallery_frames, query_frames=conf.num_audit)


def _build_probes(conf: ProbeConfig, prw: PRW | None) -> tuple[YoloPersons | None, ReidProbe | None]:
    """The YOLO person detector and the re-identification probe the settings ask for (None where not asked)."""
    need_yolo = "yolo" in conf.probes or ("reid" in conf.probes and "yolo" in conf.reid.boxes)
    if need_yolo and not conf.yolo_weights:
        raise ConfigError("YOLO boxes need benchmark.yolo_weights=<ultralytics detection weights, e.g. yolov8x.pt>")
    yolo = None
    if need_yolo:
        yolo = YoloPersons(conf.yolo_weights, conf.yolo_confidence, conf.cpu_nms_fallback, conf.yolo_device)
    if yolo is not None and yolo.untrained:
        log.warning("privacy: the YOLO person detector %s is UNTRAINED (an architecture file): its boxes mean nothing",
                    conf.yolo_weights)  # fmt: skip
    reid = ReidProbe(conf.reid, prw, yolo) if "reid" in conf.probes else None
    return yolo, reid


def _reconstruct(
    model: InversionModule, audit: SparseFeatureDataset, samples: list[AttackSample], budget_name: str
) -> tuple[list[np.ndarray], list[dict]]:
    """The attack's reconstructions of the audited images (``(H,W,3)`` uint8 each) and one row per image: its
    fidelity inside / outside the mask and the features' leakage into it. A frame whose sides are not multiples of
    the U-Net's ``2**depth`` (PRW full frames) is inverted zero-padded at the bottom / right, then cropped back."""
    recons, rows = [], []
    m = 2 ** int(getattr(model, "hparams", {}).get("depth", 0))  # the side multiple the U-Net needs
    with torch.no_grad():
        for i, s in enumerate(samples):
            item = audit[i]
            h, w = item["features"].shape[-2:]
            feats = torch.nn.functional.pad(item["features"][None], (0, -w % m, 0, -h % m))
            rec = model(feats)[0, :, :h, :w]
            recons.append((rec.permute(1, 2, 0).numpy() * 255).round().astype(np.uint8))
            row = {"image": s.name, "budget": budget_name} | masked_fidelity(rec, item["image"], item["mask"])
            row |= feature_leakage(s.features.keypoints, s.features.descriptors, s.mask)
            rows.append(row)
    return recons, rows


def _invert_budget(
    cache: FeatureCache,
    conf: PrivacyConfig,
    out_dir: Path,
    budget_name: str,
    fraction: float,
    attack_recs: list[dict],
    audit_recs: list[dict],
    perceptual: PerceptualLoss | None,
) -> tuple[list[AttackSample], list[np.ndarray], list[dict]]:
    """Train (or reuse) the attack on the budget's features of ``attack_recs`` (``attack: adaptive``: this method's;
    ``fixed``: the attacker's method's, shared by every method), then invert this method's of ``audit_recs``.

    Returns:
        the audited samples, their reconstructions (see :func:`_reconstruct`) and one row per audited image.
    """
    audit_s = _samples(cache, audit_recs, fraction)

    def train(data: SparseFeatureDataset, ckpt: Path, key: str) -> InversionModule:
        return train_attack(data, conf, ckpt, key, perceptual)

    if conf.attack == "fixed":
        name, fractions = fixed_budgets(conf, conf.budgets, budget_name)
        model, scale, channels = fixed_attack(
            conf, conf.max_keypoints, out_dir, name,
            lambda c: [s for f in fractions for s in _samples(c, attack_recs, f)], train,
            lambda scale, identity: attack_key(conf, fractions, scale, identity),
        )  # fmt: skip
        audit = SparseFeatureDataset(audit_s, scale, conf.with_score)
        check_channels(channels, int(audit[0]["features"].shape[0]), out_dir.name, conf)
    else:
        train_s = _samples(cache, attack_recs, fraction)
        scale = SparseFeatureDataset.scale_for(train_s)
        log.info("privacy %s: training the attack on %d images (%d keypoints each)", budget_name, len(train_s),
                 len(train_s[0].features))  # fmt: skip
        key = attack_key(conf, fraction, scale, cache.identity)
        ckpt = out_dir / "attack" / f"{budget_name}.ckpt"
        model = train(SparseFeatureDataset(train_s, scale, conf.with_score), ckpt, key)
        audit = SparseFeatureDataset(audit_s, scale, conf.with_score)
    recons, rows = _reconstruct(model, audit, audit_s, budget_name)
    return audit_s, recons, rows


def _means(rows: list[dict]) -> dict[str, float]:
    """Mean over the rows of each per-image figure (NaN where no row has a finite value)."""
    out = {}
    for key in (*PER_IMAGE, "keypoints_in_mask", "ink_in_mask"):
        vals = np.array([r[key] for r in rows], float)
        out[key] = float(np.nanmean(vals)) if np.isfinite(vals).any() else float("nan")
    return out


@register_benchmark(
    "privacy",
    PrivacyConfig,
    x_label="budget",
    lower_is_better=("psnr_in", "ssim_in", "keypoints_in_mask", "ink_in_mask"),
    table_keys=("error_ratio@", "psnr_in@", "psnr_out@", "keypoints_in_mask@"),
)
def run_privacy(cache: FeatureCache, conf: PrivacyConfig, out_dir: Path) -> BenchmarkResult:
    """Per budget: ``psnr_in/out``, ``ssim_in/out``, ``mae_in/out``, ``error_ratio``, ``keypoints_in_mask``,
    ``ink_in_mask`` (means over audited images), a reconstruction grid and ``privacy_report.md``."""
    check_probes(conf.probes, conf.yolo_weights, conf.source)
    prw = _read_prw(conf)
    attack_recs, audit_recs = _records(conf, prw)
    _check_keypoint_budget(conf, cache.extractor.max_keypoints, attack_recs + audit_recs)
    if not any(r["mask"].any() for r in audit_recs):
        raise DataError("no audited image has pixels of the class: nothing to audit")
    yolo, reid = _build_probes(conf, prw)  # built before training: fail early
    perceptual = None
    if conf.perceptual_weight > 0:
        perceptual = PerceptualLoss(conf.perceptual_weights, conf.perceptual_layers)
    metrics: dict[str, float] = {}
    rows: list[dict] = []
    figures: dict[str, list[np.ndarray]] = {"original": [r["image"] for r in audit_recs[: conf.grid_images]]}
    originals: dict[str, float] = {}
    for bname, fraction in conf.budgets.items():
        audit_s, recons, budget_rows = _invert_budget(
            cache, conf, out_dir, bname, fraction, attack_recs, audit_recs, perceptual
        )
        rows += budget_rows
        metrics |= {f"{k}@{bname}": v for k, v in _means(budget_rows).items()}
        figures[f"inversion@{bname}"] = recons[: conf.grid_images]
        if yolo is not None or reid is not None:
            if not originals:  # the originals' probe results are the same for every budget
                originals = run_probes(conf, [s.image for s in audit_s], audit_recs, yolo, reid, "original")
            metrics |= {f"{k}@{bname}": v for k, v in originals.items()}
            inverted = run_probes(conf, recons, audit_recs, yolo, reid, "inversion")
            metrics |= {f"{k}@{bname}": v for k, v in inverted.items()}
    metrics["images_audited"] = float(len(audit_recs))
    write_report(out_dir, conf, metrics, oracle=isinstance(getattr(cache.extractor, "masker", None), GroundTruthMasker))
    info = {"attack_images": len(attack_recs), "audit_images": len(audit_recs), "budgets": dict(conf.budgets)}
    info |= describe(conf) | ({"prw_full_frames": conf.prw_full_frames} if conf.source == "prw" else {})
    return BenchmarkResult(metrics, rows, {}, info, figures)
