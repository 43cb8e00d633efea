"""Classical baselines that need no weights: OpenCV SIFT and ORB (detector + descriptor), and SIFT descriptors
computed at another detector's keypoints (the weight-free descriptor for semavoid's dense detectors)."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from ..errors import ConfigError
from .base import FeatureMethod, Features, register_features

__all__ = ["SiftFeatures", "OrbFeatures", "sift_descriptors"]


def _gray(image: np.ndarray) -> np.ndarray:
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"expected an (H,W,3) uint8 RGB image, got {image.shape} {image.dtype}")
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


def _allowed(exclude: np.ndarray | None) -> np.ndarray | None:
    # OpenCV's detection mask is the complement: non-zero where keypoints may be found
    return None if exclude is None else np.where(exclude, 0, 255).astype(np.uint8)


class _OpenCVFeatures(FeatureMethod):
    """Detect everything the OpenCV detector finds, keep the ``max_keypoints`` best by response, describe them."""

    def _make(self) -> Any:
        raise NotImplementedError

    def extract(self, image: np.ndarray, exclude: np.ndarray | None = None) -> Features:
        gray = _gray(image)
        cv = self._make()
        kps = cv.detect(gray, _allowed(exclude))
        kps = sorted(kps, key=lambda kp: -kp.response)[: self.max_keypoints]
        kps, desc = cv.compute(gray, kps) if kps else ((), None)
        if desc is None or not len(kps):
            return Features(np.zeros((0, 2), np.float32), np.zeros(0, np.float32), np.zeros((self.dim, 0), self.dtype))
        xy = np.array([kp.pt for kp in kps], np.float32)
        sc = np.array([kp.response for kp in kps], np.float32)
        return Features.sorted(xy, sc, np.ascontiguousarray(desc.T), self.max_keypoints)


@register_features("sift")
class SiftFeatures(_OpenCVFeatures):
    """OpenCV SIFT (128-D float descriptors, L2); contrast threshold lowered so the budget can be met.

    Args:
        max_keypoints: budget (the strongest by detector response).
        contrast_threshold, edge_threshold, sigma: ``cv2.SIFT_create`` arguments.
        root_sift: Hellinger-normalise the descriptors (RootSIFT).
    """

    dim, dtype = 128, np.float32

    def __init__(
        self,
        max_keypoints: int = 2048,
        contrast_threshold: float = 0.01,
        edge_threshold: float = 10.0,
        sigma: float = 1.6,
        root_sift: bool = False,
    ):
        super().__init__(max_keypoints)
        self.contrast_threshold, self.edge_threshold, self.sigma = contrast_threshold, edge_threshold, sigma
        self.root_sift = bool(root_sift)

    def _make(self) -> Any:
        return cv2.SIFT_create(
            nfeatures=0, contrastThreshold=self.contrast_threshold, edgeThreshold=self.edge_threshold, sigma=self.sigma
        )

    def extract(self, image: np.ndarray, exclude: np.ndarray | None = None) -> Features:
        f = super().extract(image, exclude)
        if self.root_sift and len(f):
            d = f.descriptors / np.maximum(np.abs(f.descriptors).sum(0, keepdims=True), 1e-12)
            f.descriptors = np.sqrt(d).astype(np.float32)
        return f


@register_features("orb")
class OrbFeatures(_OpenCVFeatures):
    """OpenCV ORB (256-bit binary descriptors, Hamming).

    Args:
        max_keypoints: budget.
        scale_factor, n_levels, fast_threshold: ``cv2.ORB_create`` arguments.
    """

    metric = "hamming"
    dim, dtype = 32, np.uint8

    def __init__(
        self, max_keypoints: int = 2048, scale_factor: float = 1.2, n_levels: int = 8, fast_threshold: int = 10
    ):
        super().__init__(max_keypoints)
        self.scale_factor, self.n_levels, self.fast_threshold = scale_factor, n_levels, fast_threshold

    def _make(self) -> Any:
        return cv2.ORB_create(
            nfeatures=self.max_keypoints,
            scaleFactor=self.scale_factor,
            nlevels=self.n_levels,
            fastThreshold=self.fast_threshold,
        )


def sift_descriptors(image: np.ndarray, keypoints: np.ndarray, size: float = 12.0) -> tuple[np.ndarray, np.ndarray]:
    """Upright SIFT descriptors at given keypoints.

    Args:
        image: ``(H,W,3)`` uint8 RGB.
        keypoints: ``(N,2)`` ``(x, y)`` pixels.
        size: the SIFT support diameter in pixels.

    Returns:
        descriptors ``(128,N)`` float32 and a bool ``(N,)`` of the keypoints OpenCV described (it may drop some).
    """
    if size <= 0:
        raise ConfigError(f"sift descriptor size must be > 0, got {size}")
    n = len(keypoints)
    if n == 0:
        return np.zeros((128, 0), np.float32), np.zeros(0, bool)
    kps = [cv2.KeyPoint(float(x), float(y), float(size), 0.0, 1.0, 0, i) for i, (x, y) in enumerate(keypoints)]
    out, desc = cv2.SIFT_create().compute(_gray(image), kps)
    full = np.zeros((128, n), np.float32)
    kept = np.zeros(n, bool)
    if desc is not None:
        idx = np.array([kp.class_id for kp in out], int)
        full[:, idx] = desc.T
        kept[idx] = True
    return full, kept
