"""Datasets and the DataModule: images with the masks of the classes to avoid."""

from .coco import CocoDataset, build_coco_index, coco_datamodule
from .datamodule import SemanticDataModule, synthetic_datamodule
from .datasets import SyntheticScenes
from .synthetic import CLASSES, SceneConfig, render_scene

__all__ = [
    "SemanticDataModule",
    "synthetic_datamodule",
    "coco_datamodule",
    "CocoDataset",
    "build_coco_index",
    "SyntheticScenes",
    "SceneConfig",
    "render_scene",
    "CLASSES",
]
