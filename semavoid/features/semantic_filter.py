"""The ``+SN`` baseline: any feature method with keypoints filtered by a class mask at inference.

This is composition, not a new method: :class:`SemanticFilter` asks a *masker* for the pixels to avoid and passes
them as ``exclude`` to the wrapped method, which then fills its budget from the remaining pixels (the paper's
DeDoDe+SN, with a segmentation network's masks). Maskers:

- ``"gt"``: the benchmark's own class mask (an oracle segmentation network; only benchmarks that have masks);
- any :class:`~semavoid.masks.MaskSource` (e.g. a folder of masks predicted offline by a segmentation network),
  called with the benchmark record ``{"name", "height", "width", ...}``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ..errors import ConfigError, DataError
from ..masks.base import MaskSource, dilate_mask
from .base import FeatureMethod, Features

__all__ = ["SemanticFilter", "GroundTruthMasker", "Extractor", "PlainExtractor"]

# An extractor is what a benchmark calls: (image (H,W,3) uint8, record) -> Features
Extractor = Callable[[np.ndarray, Mapping[str, Any]], Features]


class GroundTruthMasker:
    """The benchmark record's own class mask (``record["mask"]``: bool ``(H,W)`` or a callable returning it).

    Args:
        dilate: margin in pixels.
    """

    def __init__(self, dilate: int = 0):
        if dilate < 0:
            raise ConfigError(f"dilate must be >= 0, got {dilate}")
        self.dilate = int(dilate)

    def __call__(self, record: Mapping[str, Any]) -> np.ndarray:
        if "mask" not in record:
            raise ConfigError(
                f"the +SN filter with masks 'gt' needs a benchmark with class masks; record {record.get('name')!r} "
                "has none. Give a mask source instead (e.g. a folder of predicted masks)."
            )
        m = record["mask"]
        m = m() if callable(m) else m
        return dilate_mask(np.asarray(m, bool), self.dilate)

    def identity(self) -> dict[str, Any]:
        return {"masks": "gt", "dilate": self.dilate}


class SemanticFilter:
    """``method`` whose keypoints avoid the masker's pixels.

    Args:
        method: any feature method.
        masker: :class:`GroundTruthMasker`, or a :class:`~semavoid.masks.MaskSource`.
    """

    uses_masks = True  # the cache keys its entries on the mask too

    def __init__(self, method: FeatureMethod, masker: GroundTruthMasker | MaskSource):
        self.method, self.masker = method, masker
        self.max_keypoints = method.max_keypoints
        self.metric = method.metric

    def __call__(self, image: np.ndarray, record: Mapping[str, Any]) -> Features:
        rec = {"height": image.shape[0], "width": image.shape[1], **record, "image": image}
        mask = np.asarray(self.masker(rec), bool)
        if mask.shape != image.shape[:2]:
            raise DataError(f"+SN mask for {record.get('name')!r} is {mask.shape}, the image is {image.shape[:2]}")
        return self.method.extract(image, exclude=mask)

    def identity(self) -> dict[str, Any]:
        """The wrapped method's identity plus what decides the masks (for the feature cache)."""
        ident = getattr(self.masker, "identity", None)
        if callable(ident):
            masks = ident()
        else:  # a MaskSource: what decides its masks
            m = self.masker
            masks = {
                "class": type(m).__qualname__,
                "avoid": m.avoid,
                "dilate": m.dilate,
                "root": getattr(m, "root", ""),
            }
        return self.method.identity() | {"semantic_filter": {k: str(v) for k, v in masks.items()}}


class PlainExtractor:
    """A feature method as an :data:`Extractor` (no filter)."""

    def __init__(self, method: FeatureMethod):
        self.method, self.max_keypoints, self.metric = method, method.max_keypoints, method.metric

    def __call__(self, image: np.ndarray, record: Mapping[str, Any]) -> Features:
        return self.method.extract(image)

    def identity(self) -> dict[str, Any]:
        return self.method.identity()
