"""The mask-source protocol: an image record -> bool mask (H,W) of the classes to avoid."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from ..errors import ConfigError
from ..identity import Identified
from ..registry import Registry

__all__ = [
    "MaskSource", "MASK_SOURCES", "register_mask_source", "build_mask_source", "dilate_mask", "on_mask", "pixel_of",
]  # fmt: skip


def _disc(pixels: int) -> np.ndarray:
    """The Euclidean disc of radius ``pixels``: every offset within ``pixels`` of the centre, ``(2r+1, 2r+1)``."""
    yy, xx = np.mgrid[-pixels : pixels + 1, -pixels : pixels + 1]
    return (yy**2 + xx**2 <= pixels**2).astype(np.uint8)


def dilate_mask(mask: Any, pixels: int) -> Any:
    """Grow a bool mask by ``pixels`` (a Euclidean disc of that radius); 0 returns the mask unchanged.

    Args:
        mask: bool ``(H,W)`` numpy array (one image, OpenCV), or a bool tensor ``(B,H,W)`` dilated on its device
            (the training batch) with the same disc.
        pixels: the radius.

    Returns:
        the grown mask, of the input's type and shape.
    """
    if pixels <= 0:
        return mask
    if isinstance(mask, torch.Tensor):
        disc = torch.from_numpy(_disc(pixels)).to(mask.device, torch.float32)[None, None]
        return F.conv2d(mask[:, None].float(), disc, padding=pixels)[:, 0] > 0
    return cv2.dilate(mask.astype(np.uint8), _disc(pixels)).astype(bool)


def pixel_of(keypoints: np.ndarray, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """The nearest pixel ``(x, y)`` (int arrays ``(N,)``, clipped to the image) of keypoints ``(N,2)`` x,y, whose
    pixel centres are at integer coordinates."""
    kp = np.asarray(keypoints, dtype=np.float64).reshape(-1, 2)
    x = np.clip(np.rint(kp[:, 0]).astype(int), 0, width - 1)
    y = np.clip(np.rint(kp[:, 1]).astype(int), 0, height - 1)
    return x, y


def on_mask(keypoints: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Bool ``(N,)``: which keypoints ``(N,2)`` x,y fall on ``mask`` ``(H,W)`` (at their nearest pixel)."""
    grid = np.asarray(mask, bool)  # once: its shape and its pixels come from the same array
    x, y = pixel_of(keypoints, *grid.shape[:2])
    return grid[y, x]


class MaskSource(Identified, ABC):
    """Where class masks come from. Nothing downstream knows which source made a mask.

    A source knows its class names and validates ``avoid`` against them at construction (unknown names fail with
    the valid list). ``source(record)`` returns the union of the avoided classes as bool ``(H,W)`` at image
    resolution, optionally dilated by ``dilate`` pixels. ``avoid=[]`` gives all-False masks (plain distillation).
    :meth:`identity` names everything that decides the masks: it is derived from the constructor's arguments
    (:class:`~semavoid.identity.Identified`), so a subclass writes none.

    Args:
        avoid: class names to avoid.
        dilate: margin in pixels added around every mask.

    Example:
        >>> import numpy as np
        >>> from semavoid import MaskSource
        >>> class Boxes(MaskSource):
        ...     '''A toy source: one fixed box per class, in every image.'''
        ...     boxes = {"person": (2, 2, 6, 8), "car": (0, 10, 4, 16)}  # y0, x0, y1, x1
        ...     @property
        ...     def class_names(self):
        ...         return tuple(self.boxes)
        ...     def class_mask(self, record):
        ...         mask = np.zeros((record["height"], record["width"]), bool)
        ...         for name in self.avoid:
        ...             y0, x0, y1, x1 = self.boxes[name]
        ...             mask[y0:y1, x0:x1] = True
        ...         return mask
        >>> record = {"name": "a.png", "height": 12, "width": 16}
        >>> mask = Boxes(avoid=["person"])(record)
        >>> mask.shape, mask.dtype, int(mask.sum())  # the 4 x 6 box
        ((12, 16), dtype('bool'), 24)
        >>> int(Boxes(avoid=["person"], dilate=1)(record).sum())  # and a 1-pixel margin around it
        44
        >>> Boxes(avoid=["pedestrian"])
        Traceback (most recent call last):
            ...
        semavoid.errors.ConfigError: unknown class name(s) ['pedestrian'] for Boxes; valid: ['person', 'car']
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

    def identity_value(self, name: str, value: Any) -> Any:
        """``avoid`` as validated (a name or a list with repeats is the same source); other arguments as given."""
        return list(self.avoid) if name == "avoid" else super().identity_value(name, value)


# entry-point group ``semavoid.masks``
MASK_SOURCES: Registry[type[MaskSource]] = Registry("mask source", MaskSource, group="semavoid.masks")
S = TypeVar("S", bound=type[MaskSource])


def register_mask_source(name: str) -> Callable[[S], S]:
    """Class decorator: make a :class:`MaskSource` subclass buildable as ``{name: <name>, ...}``."""
    return MASK_SOURCES.register(name)


def build_mask_source(spec: Mapping[str, Any]) -> MaskSource:
    """Make a mask source from ``{name: <registered name> | _target_: <class>, **options}`` (unknown options fail
    with the valid list)."""
    return MASK_SOURCES.build(spec)
