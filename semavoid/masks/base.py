"""The mask-source protocol: an image record -> bool mask (H,W) of the classes to avoid."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any

import cv2
import numpy as np

from ..errors import ConfigError

__all__ = ["MaskSource", "dilate_mask"]


def dilate_mask(mask: np.ndarray, pixels: int) -> np.ndarray:
    """Grow a bool mask by ``pixels`` (a disc of that radius); 0 returns the mask unchanged."""
    if pixels <= 0:
        return mask
    yy, xx = np.mgrid[-pixels : pixels + 1, -pixels : pixels + 1]
    k = (yy**2 + xx**2 <= pixels**2).astype(np.uint8)  # Euclidean disc: every pixel within `pixels` of the mask
    return cv2.dilate(mask.astype(np.uint8), k).astype(bool)


class MaskSource(ABC):
    """Where class masks come from. Nothing downstream knows which source made a mask.

    A source knows its class names and validates ``avoid`` against them at construction (unknown names fail with
    the valid list). ``source(record)`` returns the union of the avoided classes as bool ``(H,W)`` at image
    resolution, optionally dilated by ``dilate`` pixels. ``avoid=[]`` gives all-False masks (plain distillation).

    Args:
        avoid: class names to avoid.
        dilate: margin in pixels added around every mask.
    """

    def __init__(self, avoid: Sequence[str], dilate: int = 0):
        if isinstance(avoid, str):
            avoid = [avoid]
        names = self.class_names
        unknown = [a for a in avoid if a not in names]
        if unknown:
            raise ConfigError(f"unknown class name(s) {unknown} for {type(self).__name__}; valid: {list(names)}")
        if dilate < 0:
            raise ConfigError(f"dilate must be >= 0 pixels, got {dilate}")
        self.avoid: tuple[str, ...] = tuple(dict.fromkeys(avoid))
        self.dilate = int(dilate)

    @property
    @abstractmethod
    def class_names(self) -> tuple[str, ...]:
        """Every class name this source can mask."""

    @abstractmethod
    def class_mask(self, record: Mapping[str, Any]) -> np.ndarray:
        """Union of ``self.avoid`` for ``record`` as bool ``(H,W)``, before dilation."""

    def __call__(self, record: Mapping[str, Any]) -> np.ndarray:
        """Bool ``(H,W)`` mask of the avoided classes of ``record`` (dilated by ``self.dilate``)."""
        if not self.avoid:
            return np.zeros((int(record["height"]), int(record["width"])), bool)
        return dilate_mask(self.class_mask(record), self.dilate)
