"""What a map keeps and what it leaks: its size and accuracy, its points on the avoided class, its pose errors.

Every function reads a ``pycolmap.Reconstruction``; image coordinates come back from COLMAP's convention (corner
origin) to semavoid's (pixel centres at integers) before a mask is looked up.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..eval.relpose.pose_errors import rotation_error_deg
from .colmap import COLMAP_PIXEL_OFFSET

__all__ = [
    "pose_key", "map_statistics", "observed_on_class", "class_statistics", "align_sim3", "MIN_ALIGNED",
    "registered_cameras", "aligned_errors", "pose_errors",
]  # fmt: skip

# registered images with a ground truth that a Sim(3) alignment needs before its errors mean anything
MIN_ALIGNED = 3


def map_statistics(rec: Any, num_images: int) -> dict[str, float]:
    """Registered images (and their share of ``num_images``), 3D points, observations, mean track length and mean
    reprojection error [px] of ``rec`` (``None``: nothing was reconstructed, every count 0)."""
    if rec is None:
        return {"registered": 0, "images": num_images, "registered/fraction": 0.0, "points3D": 0,
                "observations": 0, "track_length": 0.0, "reprojection_error": float("nan")}  # fmt: skip
    reg = rec.num_reg_images()
    return {
        "registered": reg,
        "images": num_images,
        "registered/fraction": reg / max(num_images, 1),
        "points3D": rec.num_points3D(),
        "observations": rec.compute_num_observations(),
        "track_length": rec.compute_mean_track_length(),
        "reprojection_error": rec.compute_mean_reprojection_error(),
    }


def _class_hits(rec: Any, masks: Mapping[str, np.ndarray]) -> tuple[dict[int, list[int]], dict[str, dict[str, int]]]:
    """One pass over the observations of the masked registered images: point3D id -> [observations in a mask,
    observations in a masked image], and image name -> ``{observations, on_class}``."""
    per_point: dict[int, list[int]] = {}
    per_image: dict[str, dict[str, int]] = {}
    for image in rec.images.values():
        if not image.has_pose or image.name not in masks:
            continue
        mask = np.asarray(masks[image.name], bool)
        h, w = mask.shape
        obs = [p for p in image.points2D if p.has_point3D()]
        ij = np.rint(np.array([p.xy for p in obs]).reshape(-1, 2) - COLMAP_PIXEL_OFFSET).astype(int)
        hits = mask[np.clip(ij[:, 1], 0, h - 1), np.clip(ij[:, 0], 0, w - 1)]
        for p, hit in zip(obs, hits):
            counts = per_point.setdefault(p.point3D_id, [0, 0])
            counts[0] += int(hit)
            counts[1] += 1
        per_image[image.name] = {"observations": len(obs), "on_class": int(hits.sum())}
    return per_point, per_image


def observed_on_class(rec: Any, masks: Mapping[str, np.ndarray]) -> dict[int, tuple[int, int]]:
    """point3D id -> (observations in a mask, observations in an image that has a mask)."""
    return {k: (v[0], v[1]) for k, v in _class_hits(rec, masks)[0].items()}


def class_statistics(rec: Any, masks: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """Points and observations of ``rec`` on the avoided class.

    Args:
        rec: the map (``None``: nothing to count).
        masks: image name -> bool ``(H,W)`` class mask (semavoid's pixels); images without one are not counted.

    Returns:
        ``points_on_class`` (3D points with an observation inside a mask), ``points_mostly_on_class`` (with more than
        half of their masked-image observations inside), ``observations_on_class``, their fractions of the map
        (``.../fraction``), and ``per_image``: name -> ``{observations, on_class}``.
    """
    if rec is None:
        return {"points_on_class": 0, "points_mostly_on_class": 0, "observations_on_class": 0, "per_image": {}}
    per_point, per_image = _class_hits(rec, masks)
    any_in = sum(1 for i, _ in per_point.values() if i > 0)
    most_in = sum(1 for i, n in per_point.values() if 2 * i > n)
    obs_in = sum(i for i, _ in per_point.values())
    points, obs = max(rec.num_points3D(), 1), max(sum(n for _, n in per_point.values()), 1)
    return {
        "points_on_class": any_in,
        "points_mostly_on_class": most_in,
        "observations_on_class": obs_in,
        "points_on_class/fraction": any_in / points,
        "observations_on_class/fraction": obs_in / obs,
        "per_image": per_image,
    }


def align_sim3(
    R_est: np.ndarray, c_est: np.ndarray, R_gt: np.ndarray, c_gt: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray]:
    """The similarity ``x_gt = s R x_est + t`` that aligns a map's cameras to the ground truth.

    The rotation is the chordal mean of the per-camera ``R_gt_i^T R_est_i``; scale and translation then fit the
    camera centres by least squares. Orientations fix the rotation far better than the centres do when the views
    lie on an arc or a line (the centres alone leave a rotation about it loosely determined).

    Args:
        R_est, R_gt: ``(N,3,3)`` cam_from_world rotations of the map and of the truth.
        c_est, c_gt: ``(N,3)`` camera centres; ``N >= 2``.

    Returns:
        ``s``, ``R (3,3)``, ``t (3,)``.
    """
    if len(c_est) < 2:
        raise ValueError(f"a Sim(3) alignment needs at least 2 cameras, got {len(c_est)}")
    U, _, Vt = np.linalg.svd(np.einsum("nji,njk->ik", R_gt, R_est))
    R = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    xe, xg = c_est - c_est.mean(0), c_gt - c_gt.mean(0)
    s = float((xg * (xe @ R.T)).sum() / max((xe**2).sum(), 1e-12))
    return s, R, c_gt.mean(0) - s * R @ c_est.mean(0)


def pose_key(prefix: str, position: float, rotation: float) -> str:
    """The metric key of an accuracy at a (position, rotation) threshold, e.g. ``pose@0.25m,2deg`` (no ``/``: the
    comparison tables keep ``/`` for per-subset keys)."""
    return f"{prefix}@{position:g}m,{rotation:g}deg"


def registered_cameras(
    rec: Any, truth: Mapping[str, tuple[np.ndarray, np.ndarray]]
) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The registered images of ``rec`` that have a ground truth, as :func:`align_sim3` takes them.

    Args:
        rec: the map.
        truth: image name -> ground-truth ``cam_from_world`` ``(R (3,3), t (3,))``.

    Returns:
        their names, the map's ``R (N,3,3)`` and centres ``(N,3)``, the truth's ``R (N,3,3)`` and centres ``(N,3)``.
    """
    names, R_e, c_e, R_g, c_g = [], [], [], [], []
    for image in rec.images.values():
        if image.has_pose and image.name in truth:
            R, t = (np.asarray(v, float) for v in truth[image.name])
            names.append(image.name)
            R_e.append(image.cam_from_world().rotation.matrix())
            c_e.append(np.asarray(image.projection_center()))
            R_g.append(R)
            c_g.append(-R.T @ t)
    rot, centre = (-1, 3, 3), (-1, 3)
    return names, np.reshape(R_e, rot), np.reshape(c_e, centre), np.reshape(R_g, rot), np.reshape(c_g, centre)


def aligned_errors(
    sim3: tuple[float, np.ndarray, np.ndarray], R_est: np.ndarray, c_est: np.ndarray, R_gt: np.ndarray, c_gt: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Rotation [deg] and position errors of cameras of a map against the truth, the map moved by ``sim3``.

    Args:
        sim3: ``(s, R (3,3), t (3,))`` of :func:`align_sim3` (``x_gt = s R x_map + t``).
        R_est, c_est: ``(N,3,3)`` cam_from_world rotations and ``(N,3)`` centres in the map's frame.
        R_gt, c_gt: the same of the truth.

    Returns:
        ``(N,)`` rotation errors [deg] and ``(N,)`` position errors (the truth's units).
    """
    s, R_a, t_a = sim3
    rot = np.array([rotation_error_deg(R_e @ R_a.T, R_g) for R_e, R_g in zip(R_est, R_gt)])
    pos = np.linalg.norm(s * c_est @ R_a.T + t_a - c_gt, axis=1)
    return rot, pos


def pose_errors(
    rec: Any,
    truth: Mapping[str, tuple[np.ndarray, np.ndarray]],
    position_thresholds: Sequence[float],
    rotation_thresholds: Sequence[float],
) -> dict[str, float]:
    """Rotation [deg] and position errors of the registered images after aligning the map to the truth by Sim(3).

    Args:
        rec: the map.
        truth: image name -> ground-truth ``cam_from_world`` ``(R (3,3), t (3,))``.
        position_thresholds, rotation_thresholds: paired thresholds (scene units, degrees) for ``pose@i``: the
            fraction of the ground-truth images (unregistered ones count as wrong) within both.

    Returns:
        median rotation and position errors, ``pose@<pos>m,<rot>deg`` fractions and the count aligned. When fewer
        than 3 registered images have a ground truth (``rec`` None: nothing reconstructed) no image can be judged:
        every ``pose@`` is 0 and there are no medians; empty without a ``truth``.
    """
    if not truth:
        return {}
    names, R_e, c_e, R_g, c_g = registered_cameras(rec, truth) if rec is not None else ([], None, None, None, None)
    if len(names) < MIN_ALIGNED:
        return {"aligned": len(names), **{pose_key("pose", p, r): 0.0 for p, r in zip(position_thresholds,
                                                                                    rotation_thresholds)}}  # fmt: skip
    rot, pos = aligned_errors(align_sim3(R_e, c_e, R_g, c_g), R_e, c_e, R_g, c_g)
    out = {"aligned": len(names), "rotation_error_median": float(np.median(rot)), "position_error_median":
           float(np.median(pos))}  # fmt: skip
    for p_t, r_t in zip(position_thresholds, rotation_thresholds):
        ok = sum(1 for r, p in zip(rot, pos) if r <= r_t and p <= p_t)
        out[pose_key("pose", p_t, r_t)] = ok / len(truth)
    return out
