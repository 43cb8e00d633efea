"""Robust two-view geometry from matched keypoints: the relative pose and the homography, by a swappable estimator.

``estimator`` (``benchmark.estimator`` of ``relpose`` and ``hpatches``):

- ``opencv`` (the default, every documented figure): OpenCV's ``USAC_MAGSAC`` (MAGSAC++); the relative pose is the
  essential matrix on coordinates normalised by each camera's ``K``, then ``recoverPose``'s chirality check.
- ``poselib``: PoseLib's LO-RANSAC with its non-linear refinement (``pip install "semavoid[geometry]"``); the
  threshold bounds the Sampson error (relative pose) or the reprojection error (homography), in pixels.
- ``pycolmap``: COLMAP's LO-RANSAC (``estimate_essential_matrix`` with its chirality check,
  ``estimate_homography_matrix``; ``semavoid[geometry]`` or ``semavoid[maps]``), seeded so a run repeats.

Thresholds are in pixels for every estimator, each reading them its own way (MAGSAC++'s is the largest noise
scale it marginalises over), so the same value does not give the same inliers across estimators.

Pixel convention: keypoints and ``K`` put the centre of pixel ``(i, j)`` at ``(i, j)``, as every
:class:`~semavoid.features.FeatureMethod`. COLMAP puts it at ``(i + 0.5, j + 0.5)``, so the COLMAP camera gets the
shifted principal point and the keypoints the same shift (:data:`~semavoid.keypoints.COLMAP_PIXEL_OFFSET`);
OpenCV and PoseLib apply ``K`` as given. A homography estimated from point pairs alone is in the frame of its
points, so none is shifted there.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from ..config.choices import Choice
from ..keypoints import COLMAP_PIXEL_OFFSET
from ..utils import require

__all__ = ["Estimator", "require_estimator", "estimate_relative_pose", "estimate_homography"]


Pose = tuple[np.ndarray, np.ndarray, np.ndarray]


class Estimator(Choice):
    """The robust estimators (``benchmark.estimator``)."""

    opencv = "opencv"
    poselib = "poselib"
    pycolmap = "pycolmap"


def require_estimator(estimator: Any, key: str = "estimator") -> Estimator:
    """``estimator`` as a member, its package imported now (not after the features are extracted).

    Raises:
        ConfigError: an unknown name (naming ``key`` and the valid ones).
        MissingResourceError: its package is not installed (naming the extra).
    """
    est = Estimator.parse(estimator, key)
    if est is not Estimator.opencv:
        require(est.value, f"{key}={est.value}")
    return est


def _normalise(kp: np.ndarray, K: np.ndarray) -> np.ndarray:
    """``(M,2)`` pixels -> ``(M,2)`` normalised image coordinates ``K^-1 [x, y, 1]``."""
    h = np.concatenate([kp, np.ones((len(kp), 1))], 1) @ np.linalg.inv(K).T
    return np.ascontiguousarray(h[:, :2] / h[:, 2:])


def _pose_opencv(kp0, kp1, K0, K1, threshold: float, confidence: float, max_iters: int) -> Pose | None:
    # two different cameras: normalise each with its own K, then estimate with the identity camera
    pts0, pts1 = _normalise(kp0, K0), _normalise(kp1, K1)
    focal = np.mean([K0[0, 0], K0[1, 1], K1[0, 0], K1[1, 1]])
    try:
        E, mask = cv2.findEssentialMat(
            points1=pts0,
            points2=pts1,
            cameraMatrix=np.eye(3),
            method=cv2.USAC_MAGSAC,
            prob=confidence,
            threshold=threshold / focal,
            maxIters=int(max_iters),
        )
    except cv2.error:
        return None
    if E is None or mask is None or E.size == 0 or E.shape[0] % 3:
        return None
    best: Pose | None = None
    best_n = 0
    # degenerate configurations give up to 10 solutions stacked as (3k,3); keep the best-supported one
    for E_k in np.split(E, len(E) // 3):
        try:
            n, R, t, m = cv2.recoverPose(E_k, pts0, pts1, cameraMatrix=np.eye(3), mask=mask.copy())
        except cv2.error:
            continue
        if n > best_n:
            best_n, best = n, (R, t.reshape(3), m.reshape(-1) > 0)
    return best


def _poselib_ransac(threshold_key: str, threshold: float, confidence: float, max_iters: int) -> dict[str, Any]:
    # PoseLib's default floor of 1000 iterations would exceed a smaller max_iters
    iters = {"max_iterations": int(max_iters), "min_iterations": min(int(max_iters), 1000)}
    return {threshold_key: float(threshold), "success_prob": float(confidence)} | iters


def _pose_poselib(kp0, kp1, K0, K1, threshold: float, confidence: float, max_iters: int) -> Pose | None:
    poselib = require("poselib", "estimator=poselib")
    ransac = _poselib_ransac("max_epipolar_error", threshold, confidence, max_iters)
    # the image size plays no part in a pinhole camera's normalisation
    cams = [
        {"model": "PINHOLE", "width": 0, "height": 0, "params": [K[0, 0], K[1, 1], K[0, 2], K[1, 2]]} for K in (K0, K1)
    ]
    pose, info = poselib.estimate_relative_pose(kp0, kp1, *cams, ransac, {})
    inliers = np.asarray(info.get("inliers", []), bool)
    t = np.asarray(pose.t, np.float64)
    if inliers.sum() < 5 or np.linalg.norm(t) < 1e-12:  # no model: PoseLib returns the identity
        return None
    return np.asarray(pose.R, np.float64), t / np.linalg.norm(t), inliers


def _colmap_options(threshold: float, confidence: float, max_iters: int) -> Any:
    pycolmap = require("pycolmap", "estimator=pycolmap")
    opts = pycolmap.RANSACOptions()
    opts.max_error, opts.confidence = float(threshold), float(confidence)
    opts.max_num_trials, opts.min_num_trials = int(max_iters), min(int(max_iters), opts.min_num_trials)
    opts.random_seed = 0  # COLMAP's default (-1) draws a new seed each call
    return opts


def _pose_pycolmap(kp0, kp1, K0, K1, threshold: float, confidence: float, max_iters: int) -> Pose | None:
    pycolmap = require("pycolmap", "estimator=pycolmap")
    opts = _colmap_options(threshold, confidence, max_iters)
    # COLMAP's convention for both K and the keypoints (the shift cancels in E, but each half alone would not)
    params = [[K[0, 0], K[1, 1], K[0, 2] + COLMAP_PIXEL_OFFSET, K[1, 2] + COLMAP_PIXEL_OFFSET] for K in (K0, K1)]
    cams = [pycolmap.Camera(model="PINHOLE", width=0, height=0, params=p) for p in params]
    res = pycolmap.estimate_essential_matrix(kp0 + COLMAP_PIXEL_OFFSET, kp1 + COLMAP_PIXEL_OFFSET, *cams, opts)
    if res is None:
        return None
    pose = res["cam2_from_cam1"]
    t = np.asarray(pose.translation, np.float64)
    if np.linalg.norm(t) < 1e-12:
        return None
    return np.asarray(pose.rotation.matrix(), np.float64), t / np.linalg.norm(t), np.asarray(res["inlier_mask"], bool)


_RELATIVE_POSE: dict[Estimator, Callable[..., Pose | None]] = {
    Estimator.opencv: _pose_opencv,
    Estimator.poselib: _pose_poselib,
    Estimator.pycolmap: _pose_pycolmap,
}


def estimate_relative_pose(
    kp0: np.ndarray,
    kp1: np.ndarray,
    K0: np.ndarray,
    K1: np.ndarray,
    threshold_px: float = 1.0,
    confidence: float = 0.99999,
    max_iters: int = 10000,
    estimator: str = "opencv",
) -> Pose | None:
    """Relative pose from matched keypoints: a robust essential matrix, then the chirality check.

    Args:
        kp0: ``(M,2)`` matched keypoints ``(x, y)`` in image 0 (pixels, centres at integers).
        kp1: ``(M,2)`` the corresponding keypoints in image 1.
        K0: ``(3,3)`` intrinsics of camera 0.
        K1: ``(3,3)`` intrinsics of camera 1.
        threshold_px: inlier threshold in pixels (OpenCV: converted to normalised units by the mean focal length).
        confidence: RANSAC confidence.
        max_iters: RANSAC iterations (at most).
        estimator: ``opencv``, ``poselib`` or ``pycolmap`` (:class:`Estimator`).

    Returns:
        ``(R (3,3), t (3,) unit, inliers (M,) bool)`` with ``x1 = R x0 + t``, or None with fewer than 5 matches
        or when no essential matrix is found.

    Raises:
        ConfigError: an unknown ``estimator`` (naming the valid ones).
        MissingResourceError: its package is not installed.
    """
    est = require_estimator(estimator)
    kp0 = np.asarray(kp0, np.float64).reshape(-1, 2)
    kp1 = np.asarray(kp1, np.float64).reshape(-1, 2)
    if len(kp0) != len(kp1):
        raise ValueError(f"kp0 and kp1 must have the same length, got {len(kp0)} and {len(kp1)}")
    if len(kp0) < 5:  # the five-point solver's minimum
        return None
    K0, K1 = np.asarray(K0, np.float64), np.asarray(K1, np.float64)
    return _RELATIVE_POSE[est](kp0, kp1, K0, K1, float(threshold_px), float(confidence), int(max_iters))


def _homography_opencv(kp0, kp1, threshold: float, confidence: float, max_iters: int) -> np.ndarray | None:
    H, _ = cv2.findHomography(
        kp0, kp1, method=cv2.USAC_MAGSAC, ransacReprojThreshold=threshold, maxIters=max_iters, confidence=confidence
    )
    return H


def _homography_poselib(kp0, kp1, threshold: float, confidence: float, max_iters: int) -> np.ndarray | None:
    poselib = require("poselib", "estimator=poselib")
    ransac = _poselib_ransac("max_reproj_error", threshold, confidence, max_iters)
    H, info = poselib.estimate_homography(kp0, kp1, ransac, {})
    return np.asarray(H, np.float64) if info.get("num_inliers", 0) >= 4 else None


def _homography_pycolmap(kp0, kp1, threshold: float, confidence: float, max_iters: int) -> np.ndarray | None:
    res = require("pycolmap", "estimator=pycolmap").estimate_homography_matrix(
        kp0, kp1, _colmap_options(threshold, confidence, max_iters)
    )
    return None if res is None else np.asarray(res["H"], np.float64)


_HOMOGRAPHY: dict[Estimator, Callable[..., np.ndarray | None]] = {
    Estimator.opencv: _homography_opencv,
    Estimator.poselib: _homography_poselib,
    Estimator.pycolmap: _homography_pycolmap,
}


def estimate_homography(
    kp0: np.ndarray,
    kp1: np.ndarray,
    *,
    threshold: float,
    confidence: float,
    max_iters: int,
    estimator: str = "opencv",
) -> np.ndarray | None:
    """Robust homography ``(3,3)`` mapping ``kp0`` to ``kp1`` (``(M,2)`` each, pixels), or None if none is found.

    ``threshold``: the reprojection error of an inlier (pixels); ``estimator``: as
    :func:`estimate_relative_pose` (OpenCV: ``findHomography(method=USAC_MAGSAC)``).
    """
    est = require_estimator(estimator)
    if len(kp0) < 4:
        return None
    kp0, kp1 = np.asarray(kp0, np.float64).reshape(-1, 2), np.asarray(kp1, np.float64).reshape(-1, 2)
    H = _HOMOGRAPHY[est](kp0, kp1, float(threshold), float(confidence), int(max_iters))
    return None if H is None or H.shape != (3, 3) or not np.isfinite(H).all() else H
