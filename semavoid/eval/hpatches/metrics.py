"""Homography metrics of the HPatches protocol (as in ALIKE's evaluation, which the paper follows).

- MMA@t: per pair, the fraction of mutual-NN matches whose reprojection error under the ground-truth homography
  (image 1 -> image k) is ``<= t`` pixels; a pair without matches scores 0. Mean over pairs.
- MHA@t: per pair, a homography is estimated (:func:`semavoid.eval.geometry.estimate_homography`, by default
  OpenCV's USAC_MAGSAC); the four corners ``(0,0), (W-1,0), (0,H-1), (W-1,H-1)`` of image 1 are mapped with the
  estimate and the ground truth; the pair is correct when the mean corner distance is ``<= t`` pixels. No estimate
  (fewer than 4 matches, or the estimator fails) is an error of infinity.

Both thresholds are inclusive, as in ALIKE's (and D2-Net's) HPatches code: keypoints on whole pixels often have
errors of exactly 1, 2, 3 px, which ``< t`` would count one threshold later.

Pixel convention (:data:`PIXEL_CONVENTION`): keypoints and corners put the centre of the pixel in column ``i``, row
``j`` at ``(i, j)``, the convention of every :class:`~semavoid.features.FeatureMethod` (OpenCV, hloc's
``features.h5``, :func:`semavoid.keypoints.select_keypoints`, and the ALIKE keypoints of ALIKE's HPatches code), and
HPatches' ``H_1_k`` is applied to them as given. A homography does not commute with the half-pixel shift: the same
physical points given as ``i + 0.5`` (kornia's ``DeDoDe.forward``, DeDoDe's own code, COLMAP) and warped by the
same ``H`` land ``|(J - I) (0.5, 0.5)|`` px away, ``J`` the local Jacobian of ``H`` (``0.5 |s - 1|`` per axis for a
zoom ``s``; a rotation moves them too), enough to change MMA@1 on HPatches' viewpoint pairs. A method whose code
reports such points converts them (:func:`semavoid.keypoints.to_pixel_centres`) before returning its features, so
MMA and MHA do not depend on which detector's code produced the points.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = [
    "PIXEL_CONVENTION",
    "warp_points",
    "reprojection_errors",
    "match_accuracy",
    "corner_error",
]

#: The convention keypoints and homographies are evaluated in (recorded in the HPatches benchmark's ``info.json``).
PIXEL_CONVENTION = "pixel (i, j) centred at (i, j); H_1_k applied as given"


def warp_points(points: np.ndarray, H: np.ndarray) -> np.ndarray:
    """``(N,2)`` points mapped by the ``(3,3)`` homography ``H`` (points at infinity become inf)."""
    p = np.concatenate([np.asarray(points, np.float64), np.ones((len(points), 1))], 1) @ np.asarray(H, np.float64).T
    with np.errstate(divide="ignore", invalid="ignore"):
        out = p[:, :2] / p[:, 2:]
    return np.where(np.isfinite(out), out, np.inf)


def reprojection_errors(kp0: np.ndarray, kp1: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Distances ``(M,)`` between ``H(kp0)`` and ``kp1`` for matched ``(M,2)`` keypoints (:data:`PIXEL_CONVENTION`)."""
    if len(kp0) == 0:
        return np.zeros(0)
    return np.linalg.norm(warp_points(kp0, H) - np.asarray(kp1, np.float64), axis=1)


def match_accuracy(errors: np.ndarray, thresholds: Sequence[float]) -> dict[float, float]:
    """``{t: fraction of errors <= t}``; no match at all gives 0 for every threshold."""
    errors = np.asarray(errors, float)
    return {float(t): float((errors <= t).mean()) if errors.size else 0.0 for t in thresholds}


def corner_error(H_est: np.ndarray | None, H_gt: np.ndarray, width: int, height: int) -> float:
    """Mean distance of image 1's corners mapped by ``H_est`` and ``H_gt``; inf when there is no estimate."""
    if H_est is None:
        return float("inf")
    corners = np.array([[0, 0], [width - 1, 0], [0, height - 1], [width - 1, height - 1]], np.float64)
    return float(np.linalg.norm(warp_points(corners, H_est) - warp_points(corners, H_gt), axis=1).mean())
