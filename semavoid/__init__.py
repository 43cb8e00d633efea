"""semavoid: semantic-avoidance distillation of keypoint detectors.

Data flow: mask sources (``semavoid.masks``) -> datasets (``semavoid.data``) -> detectors (``semavoid.detectors``)
-> distillation module and loss (``semavoid.distill``, ``semavoid.losses``) -> callbacks (``semavoid.callbacks``)
-> evaluation (``semavoid.eval``, with feature methods in ``semavoid.features``).

Entry points as functions: :func:`train` (what ``semavoid`` runs) and :func:`evaluate` (``semavoid-eval``), both
on a config composed with Hydra's compose API from the ``semavoid.conf`` module.

``import semavoid`` is light: each public name is imported from its module on first use (PEP 562), so a script
that needs only the loss does not import Lightning, and nothing here imports the command-line layer.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.2.0"

_EXPORTS: dict[str, str] = {
    # callbacks
    "AvoidanceRate": ".callbacks",
    "DetectorPrecision": ".callbacks",
    "KeypointOverlays": ".callbacks",
    "render_overlays": ".callbacks",
    # data
    "folder_datamodule": ".data",
    "folder_records": ".data",
    "render_scene": ".data",
    "SceneConfig": ".data",
    "SemanticDataModule": ".data",
    "synthetic_datamodule": ".data",
    "SyntheticScenes": ".data",
    # detectors
    "ALIKEDDetector": ".detectors",
    "build_detector": ".detectors",
    "ClassicalDetector": ".detectors",
    "DeDoDeL": ".detectors",
    "DenseSIFTDetector": ".detectors",
    "Detector": ".detectors",
    "DISKDetector": ".detectors",
    "KeyNetResponse": ".detectors",
    "load_detector": ".detectors",
    "load_detector_weights": ".detectors",
    "register_detector": ".detectors",
    "response_to_logits": ".detectors",
    "SuperPointDetector": ".detectors",
    "TinyCNN": ".detectors",
    "TinySharedCNN": ".detectors",
    "train_detection_only": ".detectors",
    "XFeatDetector": ".detectors",
    # distill
    "DistillationModule": ".distill",
    "WarmupPlateau": ".distill",
    # errors
    "ConfigError": ".errors",
    "DataError": ".errors",
    "MissingResourceError": ".errors",
    "SemavoidError": ".errors",
    # eval
    "evaluate_avoidance": ".eval",
    # eval.hpatches.synthetic
    "write_homography_sequences": ".eval.hpatches.synthetic",
    # eval.matching.matchers
    "Matcher": ".eval.matching.matchers",
    "register_matcher": ".eval.matching.matchers",
    # eval.paper.report
    "paper_table": ".eval.paper.report",
    "read_results": ".eval.paper.report",
    # eval.core.registry
    "BenchmarkResult": ".eval.core.registry",
    "register_benchmark": ".eval.core.registry",
    # features
    "build_features": ".features",
    "FeatureMethod": ".features",
    "Features": ".features",
    "register_features": ".features",
    "SemanticFilter": ".features",
    # keypoints
    "coverage_scores": ".keypoints",
    "kept_fraction": ".keypoints",
    "on_mask_fraction": ".keypoints",
    "select_keypoints": ".keypoints",
    "to_pixel_centres": ".keypoints",
    # refine
    "refine_keypoints": ".refine",
    # losses
    "descriptor_distillation": ".losses",
    "logit_preservation": ".losses",
    "peak_prominence_hinge": ".distill.peaks",
    "mask_probability_mass": ".losses",
    "masked_distillation_kl": ".losses",
    "masked_kl_per_image": ".losses",
    # masks
    "CocoMaskSource": ".masks",
    "FolderMaskSource": ".masks",
    "MaskSource": ".masks",
    "build_mask_source": ".masks",
    "register_mask_source": ".masks",
    "SegNetMaskSource": ".masks",
    "SyntheticMaskSource": ".masks",
    # pipelines
    "evaluate": ".pipelines",
    "train": ".pipelines",
    # privacy.synthetic_prw
    "write_synthetic_prw": ".privacy.synthetic_prw",
    # viz
    "draw_keypoints": ".viz",
    "line_plot": ".viz",
    "overlay_grid": ".viz",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'semavoid' has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value  # cache: later lookups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:
    from .callbacks import AvoidanceRate, DetectorPrecision, KeypointOverlays, render_overlays
    from .data import (
        SceneConfig,
        SemanticDataModule,
        SyntheticScenes,
        folder_datamodule,
        folder_records,
        render_scene,
        synthetic_datamodule,
    )
    from .detectors import (
        ALIKEDDetector,
        ClassicalDetector,
        DeDoDeL,
        DenseSIFTDetector,
        Detector,
        DISKDetector,
        KeyNetResponse,
        SuperPointDetector,
        TinyCNN,
        TinySharedCNN,
        XFeatDetector,
        build_detector,
        load_detector,
        load_detector_weights,
        register_detector,
        response_to_logits,
        train_detection_only,
    )
    from .distill import DistillationModule, WarmupPlateau
    from .distill.peaks import peak_prominence_hinge
    from .errors import ConfigError, DataError, MissingResourceError, SemavoidError
    from .eval import evaluate_avoidance
    from .eval.core.registry import BenchmarkResult, register_benchmark
    from .eval.hpatches.synthetic import write_homography_sequences
    from .eval.matching.matchers import Matcher, register_matcher
    from .eval.paper.report import paper_table, read_results
    from .features import FeatureMethod, Features, SemanticFilter, build_features, register_features
    from .keypoints import coverage_scores, kept_fraction, on_mask_fraction, select_keypoints, to_pixel_centres
    from .losses import (
        descriptor_distillation,
        logit_preservation,
        mask_probability_mass,
        masked_distillation_kl,
        masked_kl_per_image,
    )
    from .masks import (
        CocoMaskSource,
        FolderMaskSource,
        MaskSource,
        SegNetMaskSource,
        SyntheticMaskSource,
        build_mask_source,
        register_mask_source,
    )
    from .pipelines import evaluate, train
    from .privacy.synthetic_prw import write_synthetic_prw
    from .refine import refine_keypoints
    from .viz import draw_keypoints, line_plot, overlay_grid
