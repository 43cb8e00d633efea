"""Masks of whatever moves in front of a static camera: background subtraction (temporal median, MOG2 or KNN)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import cv2
import numpy as np

from ..errors import ConfigError, DataError
from ..identity import identity_of
from .base import MaskSource, register_mask_source

__all__ = ["BackgroundMaskSource", "clean_foreground", "METHODS"]

METHODS = ("median", "mog2", "knn")


def _disc(pixels: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * pixels + 1, 2 * pixels + 1))


def clean_foreground(raw: np.ndarray, open_px: int = 1, close_px: int = 4, min_area: int = 150) -> np.ndarray:
    """Bool ``(H,W)`` foreground from a raw bool ``(H,W)`` change mask: opened (speckle off), closed (holes where a
    coat matches the wall filled), then blobs under ``min_area`` pixels dropped."""
    m = raw.astype(np.uint8)
    if open_px > 0:
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, _disc(open_px))
    if close_px > 0:
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, _disc(close_px))
    if min_area > 0:
        n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
        keep = np.zeros(n, bool)
        keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= min_area
        m = keep[labels].astype(np.uint8)
    return m.astype(bool)


@register_mask_source("background")
class BackgroundMaskSource(MaskSource):
    """Foreground of a static-camera frame against a background model fitted on frames of the same video.

    ``median``: the per-pixel temporal median of the fitting frames is the background; a pixel is foreground where
    any channel of the (blurred) frame differs from it by more than ``threshold``. ``mog2`` / ``knn``: OpenCV's
    subtractors learn from the fitting frames in order, then label each frame with the learning rate at 0, so a
    frame's mask does not depend on which frames were asked for before it (shadows count as background). Either
    way the mask is cleaned by :func:`clean_foreground`.

    Records are ``{"name", "height", "width", "image": (H,W,3) uint8 RGB}``; ``image`` must have the size of the
    fitting frames.

    Args:
        frames: ``(N,H,W,3)`` uint8 RGB frames (or a sequence of them) to fit the background on, in temporal order.
        avoid: class names to avoid (``[class_name]`` or ``[]``).
        class_name: what the moving things are called (``person`` in a pedestrian scene, ``moving`` in general).
        method: ``median``, ``mog2`` or ``knn``.
        threshold: median: grey-level difference (0-255) that counts as change; mog2/knn: their variance / distance
            threshold (OpenCV's ``varThreshold`` / ``dist2Threshold``; null in a config = OpenCV's default).
        blur: odd Gaussian kernel applied to frame and background before differencing (0 = none).
        open_px, close_px: radii of the opening and closing discs.
        min_area: smallest blob kept, in pixels of the frame.
        dilate: margin in pixels added afterwards (see :class:`~semavoid.masks.MaskSource`).
    """

    def __init__(
        self,
        frames: np.ndarray | Sequence[np.ndarray],
        avoid: Sequence[str] = ("person",),
        class_name: str = "person",
        method: str = "median",
        threshold: float | None = 30.0,
        blur: int = 5,
        open_px: int = 1,
        close_px: int = 4,
        min_area: int = 150,
        dilate: int = 0,
    ):
        self._class = str(class_name)
        super().__init__(avoid, dilate)
        if method not in METHODS:
            raise ConfigError(f"background method must be one of {list(METHODS)}, got {method!r}")
        if blur < 0 or (blur > 0 and blur % 2 == 0) or min(open_px, close_px, min_area) < 0:
            raise ConfigError("background: blur must be 0 or odd; open_px, close_px and min_area must be >= 0")
        if len(frames) < 1:
            raise DataError("background subtraction needs at least one frame to fit the background on")
        self.method, self.blur = method, int(blur)
        self.open_px, self.close_px, self.min_area = int(open_px), int(close_px), int(min_area)
        self.shape = tuple(np.asarray(frames[0]).shape[:2])
        self.threshold = threshold
        self.background = self._fit([np.asarray(f) for f in frames])

    @property
    def class_names(self) -> tuple[str, ...]:
        return (self._class,)

    def _smooth(self, image: np.ndarray) -> np.ndarray:
        return cv2.GaussianBlur(image, (self.blur, self.blur), 0) if self.blur > 1 else image

    def _fit(self, frames: list[np.ndarray]) -> np.ndarray:
        """Fit the model; returns the ``(H,W,3)`` uint8 background image (for figures and checks)."""
        for i, f in enumerate(frames):
            if f.shape[:2] != self.shape:
                raise DataError(f"background frames differ in size: frame {i} is {f.shape[:2]}, frame 0 {self.shape}")
        if self.method == "median":
            background = np.median(np.stack(frames), axis=0).astype(np.uint8)
            self._median = self._smooth(background).astype(np.int16)
            return background
        if self.method == "mog2":
            sub = cv2.createBackgroundSubtractorMOG2(history=len(frames), detectShadows=True)
            if self.threshold is not None:
                sub.setVarThreshold(float(self.threshold))
        else:
            sub = cv2.createBackgroundSubtractorKNN(history=len(frames), detectShadows=True)
            if self.threshold is not None:
                sub.setDist2Threshold(float(self.threshold))
        for f in frames:
            sub.apply(self._smooth(f))
        self._subtractor = sub
        return sub.getBackgroundImage()  # in the frames' own channel order (RGB)

    def raw_change(self, image: np.ndarray) -> np.ndarray:
        """Bool ``(H,W)`` change mask of a ``(H,W,3)`` uint8 frame, before clean-up."""
        if image.shape[:2] != self.shape:
            raise DataError(f"frame is {image.shape[:2]}, the background of its video is {self.shape}")
        smooth = self._smooth(image)
        if self.method == "median":
            diff = np.abs(smooth.astype(np.int16) - self._median).max(axis=2)
            return diff > (30.0 if self.threshold is None else float(self.threshold))
        return self._subtractor.apply(smooth, learningRate=0) == 255  # 127 = shadow

    def class_mask(self, record: Mapping[str, Any]) -> np.ndarray:
        raw = self.raw_change(np.asarray(record["image"]))
        return clean_foreground(raw, self.open_px, self.close_px, self.min_area)

    def identity_extra(self) -> dict[str, Any]:
        """A digest of the fitted background image (the frames' digest is the ``frames`` argument's)."""
        return {"background": identity_of(self.background)}
