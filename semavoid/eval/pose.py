"""Relative-pose estimation from matches and the pose-error metrics of IMC / SuperGlue.

Convention everywhere: a relative pose ``(R, t)`` maps camera-0 coordinates to camera-1 coordinates,
``x1 = R @ x0 + t`` (OpenCV's ``recoverPose`` convention; ``T_0to1`` in SuperGlue / LoFTR pair files).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import cv2
import numpy as np

from ..errors import DataError

__all__ = [
    "rotation_error_deg",
    "translation_error_deg",
    "pose_error_deg",
    "accuracy_at",
    "mean_average_accuracy",
    "estimate_relative_pose",
]


def rotation_error_deg(R_est: np.ndarray, R_gt: np.ndarray) -> float:
    """Angle in degrees of the rotation ``R_est^T R_gt`` (both ``(3,3)``), in ``[0, 180]``."""
    cos = (np.trace(np.asarray(R_est, np.float64).T @ np.asarray(R_gt, np.float64)) - 1.0) / 2.0
    # round-off can push the cosine of a near-identity rotation just past 1
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def translation_error_deg(t_est: np.ndarray, t_gt: np.ndarray) -> float:
    """Angle in degrees between two translation directions (``(3,)`` each), ignoring sign, in ``[0, 90]``.

    The essential matrix fixes ``t`` only up to scale (sign included), so ``t`` and ``-t`` count as equal, as in
    IMC and SuperGlue. A zero ``t_est`` (no direction) gives ``inf``; a zero ``t_gt`` raises :class:`DataError`.
    """
    t_est = np.asarray(t_est, np.float64).reshape(3)
    t_gt = np.asarray(t_gt, np.float64).reshape(3)
    n_gt = np.linalg.norm(t_gt)
    if n_gt < 1e-12:
        raise DataError(
            "the ground-truth translation is zero: a pure rotation has no translation direction to compare; drop "
            "such pairs (e.g. raise min_baseline)"
        )
    n_est = np.linalg.norm(t_est)
    if n_est < 1e-12:
        return float("inf")
    cos = abs(float(t_est @ t_gt)) / (n_est * n_gt)
    return float(np.degrees(np.arccos(min(cos, 1.0))))


def pose_error_deg(R_est: np.ndarray, t_est: np.ndarray, R_gt: np.ndarray, t_gt: np.ndarray) -> float:
    """The pose error of IMC / SuperGlue: max of rotation and translation errors (degrees); shapes as above."""
    return max(rotation_error_deg(R_est, R_gt), translation_error_deg(t_est, t_gt))


def accuracy_at(errors: Iterable[float], thresholds: Sequence[float]) -> dict[float, float]:
    """``{t: fraction of errors < t}`` for each threshold; ``inf`` (a failure) never counts as correct.

    Args:
        errors: ``(P,)`` errors in degrees (``inf`` for failures).
        thresholds: thresholds in degrees.

    Returns:
        fraction per threshold; NaN for an empty ``errors``.
    """
    err = np.asarray(list(errors), np.float64)
    if err.size == 0:
        return {float(t): float("nan") for t in thresholds}
    # NaN compares False, so it also counts as wrong
    return {float(t): float(np.mean(err < t)) for t in thresholds}


def mean_average_accuracy(errors: Iterable[float], max_threshold: int = 10) -> float:
    """IMC-style mAA: mean of :func:`accuracy_at` over the thresholds ``1, 2, ..., max_threshold`` degrees.

    Args:
        errors: ``(P,)`` errors in degrees (``inf`` for failures).
        max_threshold: the largest threshold (an integer number of degrees, >= 1).
    """
    if int(max_threshold) < 1:
        raise ValueError(f"max_threshold must be >= 1, got {max_threshold}")
    acc = accuracy_at(errors, [float(t) for t in range(1, int(max_threshold) + 1)])
    return float(np.mean(list(acc.values())))


def _normalise(kp: np.ndarray, K: np.ndarray) -> np.ndarray:
    """``(M,2)`` pixels -> ``(M,2)`` normalised image coordinates ``K^-1 [x, y, 1]``."""
    h = np.concatenate([kp, np.ones((len(kp), 1))], 1) @ np.linalg.inv(K).T
    return np.ascontiguousarray(h[:, :2] / h[:, 2:])


def estimate_relative_pose(
    kp0: np.ndarray,
    kp1: np.ndarray,
    K0: np.ndarray,
    K1: np.ndarray,
    threshold_px: float = 1.0,
    confidence: float = 0.99999,
    max_iters: int = 10000,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Relative pose from matched keypoints: essential matrix by MAGSAC++, then the chirality check.

    Args:
        kp0: ``(M,2)`` matched keypoints ``(x, y)`` in image 0 (pixels).
        kp1: ``(M,2)`` the corresponding keypoints in image 1.
        K0: ``(3,3)`` intrinsics of camera 0.
        K1: ``(3,3)`` intrinsics of camera 1.
        threshold_px: inlier threshold in pixels (converted to normalised units by the mean focal length).
        confidence: RANSAC confidence.
        max_iters: RANSAC iterations.

    Returns:
        ``(R (3,3), t (3,) unit, inliers (M,) bool)`` with ``x1 = R x0 + t``, or None with fewer than 5 matches
        or when no essential matrix is found.
    """
    kp0 = np.asarray(kp0, np.float64).reshape(-1, 2)
    kp1 = np.asarray(kp1, np.float64).reshape(-1, 2)
    if len(kp0) != len(kp1):
        raise ValueError(f"kp0 and kp1 must have the same length, got {len(kp0)} and {len(kp1)}")
    if len(kp0) < 5:  # the five-point solver's minimum
        return None
    K0, K1 = np.asarray(K0, np.float64), np.asarray(K1, np.float64)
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
            threshold=threshold_px / focal,
            maxIters=int(max_iters),
        )
    except cv2.error:
        return None
    if E is None or mask is None or E.size == 0 or E.shape[0] % 3:
        return None
    best: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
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
