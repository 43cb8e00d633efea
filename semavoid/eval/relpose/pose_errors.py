"""The pose-error metrics of IMC / SuperGlue (the estimation is :func:`semavoid.eval.geometry.estimate_relative_pose`).

Convention everywhere: a relative pose ``(R, t)`` maps camera-0 coordinates to camera-1 coordinates,
``x1 = R @ x0 + t`` (OpenCV's ``recoverPose`` convention; ``T_0to1`` in SuperGlue / LoFTR pair files).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from ...errors import DataError

__all__ = [
    "rotation_error_deg",
    "translation_error_deg",
    "pose_error_deg",
    "accuracy_at",
    "mean_average_accuracy",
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
