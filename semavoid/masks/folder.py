"""Masks from a folder of label PNGs, one per image (same file stem)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..errors import ConfigError, DataError, MissingResourceError
from .base import MaskSource, register_mask_source

__all__ = ["FolderMaskSource"]


@register_mask_source("folder")
class FolderMaskSource(MaskSource):
    """Label images ``root/<image stem>.png``: single-channel, each class one pixel value.

    Args:
        root: folder of the label PNGs.
        classes: class name -> pixel value, e.g. ``{"person": 15}`` for VOC indices or ``{"object": 255}``.
        avoid: class names to avoid.
        dilate: margin in pixels.
    """

    def __init__(self, root: str | Path, classes: Mapping[str, int], avoid: Sequence[str], dilate: int = 0):
        if not classes:
            raise ConfigError("FolderMaskSource needs a non-empty classes mapping (name -> pixel value)")
        self._classes = {str(k): int(v) for k, v in classes.items()}
        super().__init__(avoid, dilate)
        self.root = Path(root)
        if not self.root.is_dir():
            raise MissingResourceError(f"mask folder not found: {self.root}")

    @property
    def class_names(self) -> tuple[str, ...]:
        return tuple(self._classes)

    def identity_value(self, name: str, value: Any) -> Any:
        """``root`` as an absolute path (the same folder however it was named)."""
        return str(self.root.resolve()) if name == "root" else super().identity_value(name, value)

    def path_for(self, record: Mapping[str, Any]) -> Path:
        """The label file of ``record`` (by the stem of ``record["name"]``)."""
        return self.root / f"{Path(str(record['name'])).stem}.png"

    def class_mask(self, record: Mapping[str, Any]) -> np.ndarray:
        path = self.path_for(record)
        labels = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if labels is None:
            raise DataError(f"missing or unreadable mask file {path}")
        if labels.ndim == 3:
            labels = labels[..., 0]
        shape = (int(record["height"]), int(record["width"]))
        if labels.shape != shape:
            raise DataError(f"mask {path} is {labels.shape}, its image is {shape}")
        return np.isin(labels, [self._classes[a] for a in self.avoid])
