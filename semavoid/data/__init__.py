"""Datasets and the DataModule: images with the masks of the classes to avoid."""

from .datamodule import SemanticDataModule, synthetic_datamodule
from .datasets import SyntheticScenes
from .synthetic import CLASSES, SceneConfig, render_scene

__all__ = ["SemanticDataModule", "synthetic_datamodule", "SyntheticScenes", "SceneConfig", "render_scene", "CLASSES"]
