"""semavoid: semantic-avoidance distillation of keypoint detectors.

Data flow: mask sources (``semavoid.masks``) -> datasets (``semavoid.data``) -> detectors (``semavoid.detectors``)
-> distillation module and loss (``semavoid.distill``, ``semavoid.losses``) -> callbacks (``semavoid.callbacks``)
-> evaluation (``semavoid.eval``).
"""

from .callbacks import AvoidanceRate, KeypointOverlays
from .data import SemanticDataModule, SyntheticScenes, synthetic_datamodule
from .detectors import (
    ClassicalDetector,
    DeDoDeL,
    Detector,
    TinyCNN,
    build_detector,
    load_detector_weights,
    register_detector,
)
from .distill import DistillationModule, WarmupPlateau
from .errors import ConfigError, DataError, MissingResourceError, SemavoidError
from .eval import evaluate_avoidance
from .keypoints import kept_fraction, on_mask_fraction, select_keypoints
from .losses import mask_probability_mass, masked_distillation_kl, masked_kl_per_image
from .masks import FolderMaskSource, MaskSource, SyntheticMaskSource

__version__ = "0.1.0"

__all__ = [
    "AvoidanceRate",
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
    "load_detector_weights",
    "mask_probability_mass",
    "masked_distillation_kl",
    "masked_kl_per_image",
    "on_mask_fraction",
    "register_detector",
    "select_keypoints",
    "synthetic_datamodule",
]
