"""semavoid: semantic-avoidance distillation of keypoint detectors.

Data flow: mask sources (``semavoid.masks``) -> datasets (``semavoid.data``) -> detectors (``semavoid.detectors``)
-> distillation module and loss (``semavoid.distill``, ``semavoid.losses``) -> callbacks (``semavoid.callbacks``)
-> evaluation (``semavoid.eval``, with feature methods in ``semavoid.features``).

Entry points as functions: :func:`train` (what ``semavoid`` runs) and :func:`evaluate` (``semavoid-eval``), both
on a config composed with Hydra's compose API from the ``semavoid.conf`` module.
"""

from . import _torchvision  # noqa: F401  (first: it lets lightning import next to a mismatched torchvision)
from .callbacks import AvoidanceRate, KeypointOverlays, render_overlays
from .cli.evaluate import evaluate
from .cli.train import train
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
    ClassicalDetector,
    DeDoDeL,
    Detector,
    TinyCNN,
    build_detector,
    load_detector,
    load_detector_weights,
    register_detector,
    response_to_logits,
)
from .distill import DistillationModule, WarmupPlateau
from .errors import ConfigError, DataError, MissingResourceError, SemavoidError
from .eval import evaluate_avoidance
from .eval.make_hpatches import write_homography_sequences
from .eval.registry import BenchmarkResult, register_benchmark
from .features import FeatureMethod, Features, SemanticFilter, build_features, register_features
from .keypoints import kept_fraction, on_mask_fraction, select_keypoints
from .losses import mask_probability_mass, masked_distillation_kl, masked_kl_per_image
from .masks import CocoMaskSource, FolderMaskSource, MaskSource, SegNetMaskSource, SyntheticMaskSource
from .privacy.synthetic_prw import write_synthetic_prw
from .viz import draw_keypoints, line_plot, overlay_grid

__version__ = "0.1.0"

__all__ = [
    "SceneConfig",
    "SegNetMaskSource",
    "draw_keypoints",
    "line_plot",
    "overlay_grid",
    "render_overlays",
    "render_scene",
    "response_to_logits",
    "AvoidanceRate",
    "BenchmarkResult",
    "CocoMaskSource",
    "FeatureMethod",
    "Features",
    "SemanticFilter",
    "build_features",
    "evaluate",
    "folder_datamodule",
    "folder_records",
    "register_benchmark",
    "register_features",
    "train",
    "write_homography_sequences",
    "write_synthetic_prw",
    "ClassicalDetector",
    "ConfigError",
    "DataError",
    "DeDoDeL",
    "Detector",
    "DistillationModule",
    "FolderMaskSource",
    "KeypointOverlays",
    "MaskSource",
    "MissingResourceError",
    "SemanticDataModule",
    "SemavoidError",
    "SyntheticMaskSource",
    "SyntheticScenes",
    "TinyCNN",
    "WarmupPlateau",
    "build_detector",
    "evaluate_avoidance",
    "kept_fraction",
    "load_detector",
    "load_detector_weights",
    "mask_probability_mass",
    "masked_distillation_kl",
    "masked_kl_per_image",
    "on_mask_fraction",
    "register_detector",
    "select_keypoints",
    "synthetic_datamodule",
]
