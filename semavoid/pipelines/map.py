"""One map from a composed ``semavoid-map`` config: the feature method and matcher of ``semavoid-eval``, the map
stages of :mod:`semavoid.maps`."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from ..errors import ConfigError
from ..eval.core.registry import validated_config
from ..eval.matching.matchers import build_matcher
from ..maps.build import MapOptions, build_map
from ..maps.folder import read_map_folder
from .evaluate import _extractor

log = logging.getLogger("semavoid.maps")

__all__ = ["make_map", "MAP_KEYS"]

MAP_KEYS = {"images", "features", "sn", "output", "max_keypoints", "classes", "avoid", "map", "thresholds", "matcher",
            "semantic_filter"}  # fmt: skip


def make_map(cfg: DictConfig) -> dict[str, Any]:
    """Map ``cfg.images`` with ``cfg.features`` into ``cfg.output``; return the map's summary."""
    unknown = sorted(set(cfg) - MAP_KEYS)
    if unknown:
        raise ConfigError(f"unknown key(s) {unknown}; valid: {sorted(MAP_KEYS)}")
    opts = validated_config(MapOptions, OmegaConf.to_container(cfg.map, resolve=True), "map")
    feats = cfg.features.copy()
    OmegaConf.set_struct(feats, False)
    feats.max_keypoints = int(cfg.max_keypoints)  # the map's budget, not the benchmarks' default
    extractor = _extractor(feats, bool(cfg.sn), cfg)
    matcher = build_matcher(
        OmegaConf.to_container(cfg.matcher, resolve=True), extractor.method, OmegaConf.to_container(feats, resolve=True)
    )
    thresholds = [tuple(float(v) for v in pair) for pair in cfg.thresholds]
    folder = read_map_folder(
        cfg.images, classes=OmegaConf.to_container(cfg.classes), avoid=list(cfg.avoid), thresholds=thresholds
    )
    out = Path(cfg.output)
    summary = build_map(folder.inputs, extractor, matcher, out, opts, metric=extractor.method.metric)
    log.info("map: %s", {k: summary[k] for k in ("registered", "images", "points3D") if k in summary})
    return summary
