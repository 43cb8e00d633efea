"""``semavoid-detect``: a trained (or pretrained) detector on your images, features into an hloc-layout file."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from ..detectors.loading import load_detector
from ..errors import ConfigError, SemavoidError
from ..features.dense import DetectorFeatures
from ..inference import DetectionReport, detect_folder, list_images
from ..masks.base import build_mask_source
from .common import report_and_exit, run_app

log = logging.getLogger("semavoid")

__all__ = ["detect", "main"]

KEYS = {"detector", "input", "output", "max_keypoints", "selection", "nms", "border", "refine", "descriptor", "sn",
        "overlay", "batch_size", "num_workers", "overwrite", "device"}  # fmt: skip
DESCRIPTORS: dict[str, dict[str, Any] | None] = {
    "none": None,
    "sift": {"name": "sift"},
    "dedode_b": {"name": "dedode", "weights": "B-upright"},
    "dedode_g": {"name": "dedode", "weights": "G-upright"},
    "own": {"name": "own"},  # the detector's own descriptors (DISK, ALIKED, XFeat)
}


def _descriptor(value: Any) -> dict[str, Any] | None:
    if isinstance(value, DictConfig):
        return OmegaConf.to_container(value, resolve=True)  # type: ignore[return-value]
    if str(value) not in DESCRIPTORS:
        raise ConfigError(f"descriptor must be one of {sorted(DESCRIPTORS)} or a descriptor config, got {value!r}")
    return DESCRIPTORS[str(value)]


def detect(cfg: DictConfig) -> DetectionReport:
    """Run detection as configured (see ``conf/detect.yaml``)."""
    unknown = sorted(set(cfg) - KEYS)
    if unknown:
        raise ConfigError(f"unknown option(s) {unknown}; valid: {sorted(KEYS)}")
    missing = [k for k in ("detector", "input", "output") if OmegaConf.is_missing(cfg, k)]
    if missing:
        raise ConfigError(
            f"set {', '.join(f'{k}=...' for k in missing)} (e.g. detector=student.pt input=DIR output=f.h5)"
        )
    items = list_images(cfg.input)
    spec = cfg.detector
    det = load_detector(OmegaConf.to_container(spec, resolve=True) if isinstance(spec, DictConfig) else str(spec))
    method = DetectorFeatures(
        det,
        _descriptor(cfg.descriptor),
        cfg.max_keypoints,
        nms=cfg.nms,
        border=cfg.border,
        device=cfg.device,
        selection=cfg.selection,
        refine=cfg.refine,
    )
    masks = build_mask_source(OmegaConf.to_container(cfg.sn, resolve=True)) if cfg.sn is not None else None
    if getattr(masks, "untrained", False):
        log.warning("the +SN masks come from an UNTRAINED segmentation network (no weights given): timing only")
    report = detect_folder(
        method,
        items,
        cfg.output,
        mask_source=masks,
        overlay_dir=cfg.overlay,
        batch_size=cfg.batch_size,
        num_workers=cfg.num_workers,
        overwrite=cfg.overwrite,
    )
    print(f"{Path(cfg.output)}: {report}")
    return report


@hydra.main(version_base="1.3", config_path="../conf", config_name="detect")
def _hydra_main(cfg: DictConfig) -> None:
    try:
        detect(cfg)
    except SemavoidError as exc:
        report_and_exit("semavoid-detect", exc)


def main() -> None:
    """Console-script entry point."""
    run_app("semavoid-detect", _hydra_main)


if __name__ == "__main__":
    main()
