"""Ground-truth correspondences of the embedded courtyard: where a keypoint of one view truly lies in another.

Every surface of :func:`~semavoid.maps.scene.render_multiview_scene` is a plane, so a pixel of view ``a`` on plane
``p`` lies at ``H_b[p] @ inv(H_a[p])`` of view ``b``, exactly. This separates a feature method's two sources of map
error: how far its keypoints move between views (localisation) and which keypoint its descriptors pair with
(matching); COLMAP's reprojection error mixes both.
"""

from __future__ import annotations

import numpy as np

from .scene import MultiViewScene

__all__ = ["true_positions", "match_errors"]


def _pixels(xy: np.ndarray, hw: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest pixel ``(row, col)`` of each ``(x, y)`` and whether it lies inside the view."""
    col, row = np.rint(xy[:, 0]), np.rint(xy[:, 1])
    inside = np.isfinite(col) & np.isfinite(row) & (col >= 0) & (row >= 0) & (col < hw[1]) & (row < hw[0])
    return np.where(inside, row, 0).astype(int), np.where(inside, col, 0).astype(int), inside


def true_positions(scene: MultiViewScene, a: int, b: int, keypoints: np.ndarray) -> np.ndarray:
    """Where keypoints of view ``a`` truly lie in view ``b``.

    Args:
        scene: the rendered courtyard (its ``surfaces`` and ``homographies``).
        a, b: view indices.
        keypoints: ``(N,2)`` ``(x, y)`` pixels of view ``a`` (semavoid's convention, pixel centres at integers).

    Returns:
        ``(N,2)`` float64 ``(x, y)`` in view ``b``; NaN where the keypoint's nearest pixel sees the sky, or its
        point of the plane falls outside view ``b`` or is hidden there by a nearer surface.
    """
    kp = np.asarray(keypoints, np.float64).reshape(-1, 2)
    out = np.full_like(kp, np.nan)
    row, col, inside = _pixels(kp, scene.surfaces[a].shape)
    plane = np.where(inside, scene.surfaces[a][row, col], -1)
    for p in np.unique(plane[plane >= 0]):
        sel = plane == p
        G = scene.homographies[b][p] @ np.linalg.inv(scene.homographies[a][p])
        x = np.c_[kp[sel], np.ones(sel.sum())] @ G.T
        out[sel] = np.where(x[:, 2:] > 0, x[:, :2] / x[:, 2:], np.nan)
    row, col, inside = _pixels(out, scene.surfaces[b].shape)
    seen = inside & (scene.surfaces[b][row, col] == plane)
    out[~seen] = np.nan
    return out


def match_errors(
    scene: MultiViewScene, a: int, b: int, keypoints_a: np.ndarray, keypoints_b: np.ndarray, matches: np.ndarray
) -> np.ndarray:
    """True error of each match between views ``a`` and ``b``: the distance from its keypoint in ``b`` to where its
    keypoint in ``a`` truly lies in ``b``.

    Args:
        keypoints_a, keypoints_b: ``(Na,2)``, ``(Nb,2)`` pixels.
        matches: ``(M,2)`` index pairs ``(ia, ib)``.

    Returns:
        ``(M,)`` float64 pixels; NaN where :func:`true_positions` has no answer.

    Example:
        >>> from semavoid.maps.scene import MultiViewConfig, render_multiview_scene
        >>> scene = render_multiview_scene(0, MultiViewConfig(views=2, queries=0, height=72, width=96))
        >>> kp_a = np.array([[48.0, 50.0]])
        >>> kp_b = true_positions(scene, 0, 1, kp_a) + [2.0, 0.0]
        >>> match_errors(scene, 0, 1, kp_a, kp_b, np.array([[0, 0]])).round(6).tolist()
        [2.0]
    """
    m = np.asarray(matches, int).reshape(-1, 2)
    truth = true_positions(scene, a, b, np.asarray(keypoints_a)[m[:, 0]])
    return np.linalg.norm(truth - np.asarray(keypoints_b, np.float64)[m[:, 1]], axis=1)
