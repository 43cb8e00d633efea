"""Localisation of held-out query images against a map, as hloc's ``localize_sfm`` does it.

Each query is matched against the registered map images; a match to a map keypoint that observes a 3D point is a
2D-3D correspondence, and COLMAP's LO-RANSAC P3P with a non-linear refinement
(``pycolmap.estimate_and_refine_absolute_pose``) turns the correspondences into the query's ``cam_from_world``.
The map image's keypoint ``i`` is ``points2D[i]`` of the reconstruction because the database holds the keypoints in
the order of the features (:func:`semavoid.maps.colmap.import_database`); :func:`localize_queries` checks that.
Query keypoints enter COLMAP shifted by :data:`~semavoid.maps.colmap.COLMAP_PIXEL_OFFSET`, as the map's did.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ConfigError, DataError
from ..eval.matching.matchers import Matcher
from ..features import Features
from .colmap import COLMAP_PIXEL_OFFSET, require_pycolmap
from .query_camera import bogus_camera, map_camera, query_camera
from .stats import MIN_ALIGNED, align_sim3, aligned_errors, pose_key, registered_cameras

if TYPE_CHECKING:
    import pycolmap

log = logging.getLogger("semavoid.maps")

__all__ = ["DEFAULT_THRESHOLDS", "localize_queries"]

# hloc's (and the Aachen benchmark's) position [m] / rotation [deg] accuracy thresholds
DEFAULT_THRESHOLDS = ((0.25, 2.0), (0.5, 5.0), (5.0, 10.0))
# a P3P sample is 3 points; with no 4th there is nothing to tell a pose from a guess
MIN_CORRESPONDENCES = 4
# px: the map's keypoints come back from COLMAP as float32 plus the offset
_KEYPOINT_TOLERANCE = 1e-2

Pose = tuple[np.ndarray, np.ndarray]


@dataclass
class _MapImage:
    """A registered map image: its features, ``(W, H)`` and the 3D point of each keypoint (``-1``: none)."""

    name: str
    features: Features
    size: tuple[int, int]
    point3D_ids: np.ndarray


def _map_images(rec: Any, map_features: Mapping[str, Features]) -> list[_MapImage]:
    """The registered images of ``rec`` with their features, checked to be the ones the map was built from."""
    out = []
    for image in sorted((im for im in rec.images.values() if im.has_pose), key=lambda im: im.name):
        if image.name not in map_features:
            raise DataError(f"map image {image.name} has no features in map_features")
        feats = map_features[image.name]
        xy = np.array([p.xy for p in image.points2D], float).reshape(-1, 2) - COLMAP_PIXEL_OFFSET
        if len(xy) != len(feats) or (len(xy) and np.abs(xy - feats.keypoints).max() > _KEYPOINT_TOLERANCE):
            raise DataError(
                f"map image {image.name}: its {len(feats)} features are not the {len(xy)} keypoints the map holds "
                "(features of another run or method?)"
            )
        ids = np.array([p.point3D_id if p.has_point3D() else -1 for p in image.points2D], np.int64)
        out.append(_MapImage(image.name, feats, (image.camera.width, image.camera.height), ids))
    return out


def _correspondences(
    query: Features, size: tuple[int, int], index: Sequence[_MapImage], matcher: Matcher, top_n: int | None
) -> tuple[np.ndarray, int, int]:
    """Unique ``(query keypoint, point3D id)`` pairs ``(K,2)`` from the ``top_n`` map images with the most raw
    matches (all with None), with the raw matches and the map images they come from."""
    matched = []
    for m in index:
        pairs = np.asarray(matcher.match(query, m.features, size, m.size), np.int64).reshape(-1, 2)
        if len(pairs) and (pairs.min() < 0 or pairs[:, 0].max() >= len(query) or pairs[:, 1].max() >= len(m.features)):
            raise DataError(f"the matcher returned indices outside the keypoints of the query or of {m.name}")
        matched.append((pairs, m))
    matched.sort(key=lambda pm: -len(pm[0]))  # stable: ties keep the map's name order
    matched = matched[:top_n] if top_n is not None else matched
    corr = [np.c_[pairs[:, 0], m.point3D_ids[pairs[:, 1]]] for pairs, m in matched]
    corr = np.concatenate(corr) if corr else np.zeros((0, 2), np.int64)
    corr = np.unique(corr[corr[:, 1] >= 0], axis=0)  # a 3D point seen by several map images counts once
    return corr, sum(len(p) for p, _ in matched), len(matched)


@dataclass
class _Settings:
    """What every query is localised with."""

    matcher: Matcher
    top_n: int | None
    min_inliers: int
    options: Any  # pycolmap.AbsolutePoseEstimationOptions
    estimate_camera: bool = False  # the queries' intrinsics are unknown: estimate and refine the focal length


def _localize_one(
    query: Features, size: tuple[int, int], index: Sequence[_MapImage], rec: Any, camera: Any, settings: _Settings
) -> tuple[dict[str, Any], Pose | None]:
    """One query's report (``success``, ``inliers``, ``correspondences``, ``matches``, ``map_images`` and, when it
    is localised, ``cam_from_world`` as hloc's ``qw qx qy qz tx ty tz``) and its pose ``(R, t)`` in the map."""
    pycolmap = require_pycolmap()
    corr, matches, used = _correspondences(query, size, index, settings.matcher, settings.top_n)
    report: dict[str, Any] = {"success": False, "inliers": 0, "correspondences": len(corr), "matches": matches,
                              "map_images": used}  # fmt: skip
    if len(corr) < MIN_CORRESPONDENCES:
        return report, None
    points2D = query.keypoints[corr[:, 0]].astype(np.float64) + COLMAP_PIXEL_OFFSET
    points3D = np.array([rec.points3D[int(i)].xyz for i in corr[:, 1]], np.float64)
    refinement = pycolmap.AbsolutePoseRefinementOptions()
    refinement.refine_focal_length = refinement.refine_extra_params = settings.estimate_camera
    ret = pycolmap.estimate_and_refine_absolute_pose(points2D, points3D, camera, settings.options, refinement)
    if ret is None:
        return report, None
    report["inliers"] = int(ret["num_inliers"])
    if report["inliers"] < settings.min_inliers:
        return report, None
    if settings.estimate_camera:
        report["camera"] = [float(v) for v in camera.params]  # refined in place: SIMPLE_RADIAL (f, cx, cy, k)
        if bogus_camera(camera):  # a focal length or distortion COLMAP's mapper would refuse
            return report, None
    pose = ret["cam_from_world"]
    qx, qy, qz, qw = pose.rotation.quat
    report["success"] = True
    report["cam_from_world"] = [float(v) for v in (qw, qx, qy, qz, *pose.translation)]
    return report, (pose.rotation.matrix(), np.asarray(pose.translation, float))


def _truth_metrics(
    rec: Any,
    truth: Mapping[str, Pose],
    reports: Mapping[str, dict[str, Any]],
    poses: Mapping[str, Pose],
    thresholds: Sequence[tuple[float, float]],
) -> dict[str, Any]:
    """Errors of the localised queries in the truth's frame (added to their reports) and the recall at each
    ``(position, rotation)`` threshold over the queries that have a ground truth, failures counted as wrong."""
    names, R_e, c_e, R_g, c_g = registered_cameras(rec, truth)
    judged = [q for q in reports if q in truth]
    located = [q for q in judged if q in poses] if len(names) >= MIN_ALIGNED else []
    if len(names) < MIN_ALIGNED:
        log.warning("no query errors: %d registered map images have a ground truth, %d needed", len(names), MIN_ALIGNED)
    if len(judged) < len(reports):
        log.warning("%d of %d queries have no ground truth and no errors", len(reports) - len(judged), len(reports))
    if located:
        R_q = np.array([poses[q][0] for q in located])
        c_q = np.array([-R.T @ t for R, t in (poses[q] for q in located)])
        R_t = np.array([np.asarray(truth[q][0], float) for q in located])
        c_t = np.array([-np.asarray(R, float).T @ np.asarray(t, float) for R, t in (truth[q] for q in located)])
        rot, pos = aligned_errors(align_sim3(R_e, c_e, R_g, c_g), R_q, c_q, R_t, c_t)
        for q, r, p in zip(located, rot, pos):
            reports[q].update(rotation_error=float(r), position_error=float(p))
    out: dict[str, Any] = {"aligned": len(names)}
    for p_t, r_t in thresholds:
        ok = sum(1 for q in located if reports[q]["rotation_error"] <= r_t and reports[q]["position_error"] <= p_t)
        # no query can be judged against fewer than 3 aligned map images: each counts as wrong
        recall = (ok / len(judged) if len(names) >= MIN_ALIGNED else 0.0) if judged else np.nan
        out[pose_key("localization", p_t, r_t)] = recall
    for key in ("rotation_error", "position_error"):
        out[f"query_{key}_median"] = float(np.median([reports[q][key] for q in located])) if located else np.nan
    return out


def _localize_all(
    query_features: Mapping[str, Features],
    query_sizes: Mapping[str, tuple[int, int]],
    index: Sequence[_MapImage],
    rec: Any,
    camera: Any,
    settings: _Settings,
) -> tuple[dict[str, dict[str, Any]], dict[str, Pose]]:
    """The report of every query and the map-frame pose of those localised; unusable queries are logged and
    reported with the reason under ``skipped``."""
    reports: dict[str, dict[str, Any]] = {}
    poses: dict[str, Pose] = {}
    for name, feats in query_features.items():
        try:
            if not np.isfinite(feats.keypoints).all():
                raise DataError("NaN or infinite keypoints")
            cam = query_camera(camera, query_sizes[name])
        except DataError as e:
            log.warning("skipped query %s: %s", name, e)
            reports[name] = {"success": False, "inliers": 0, "correspondences": 0, "matches": 0, "map_images": 0,
                             "skipped": str(e)}  # fmt: skip
            continue
        reports[name], pose = _localize_one(feats, query_sizes[name], index, rec, cam, settings)
        if pose is not None:
            poses[name] = pose
    return reports, poses


def localize_queries(
    rec: pycolmap.Reconstruction,
    map_features: Mapping[str, Features],
    query_features: Mapping[str, Features],
    query_sizes: Mapping[str, tuple[int, int]],
    matcher: Matcher,
    camera: pycolmap.Camera | Sequence[float] | None = None,
    *,
    truth: Mapping[str, Pose] | None = None,
    thresholds: Sequence[tuple[float, float]] = DEFAULT_THRESHOLDS,
    top_n: int | None = None,
    max_error: float = 12.0,
    min_inliers: int = 30,
    seed: int = 0,
) -> dict[str, Any]:
    """Localise each query against the map ``rec`` from its 2D-3D matches, and score the poses against ``truth``.

    Args:
        rec: the map.
        map_features: name -> features of every registered map image, the ones the map was built from (keypoint
            ``i`` is ``points2D[i]``).
        query_features: name -> features of each query (``(N,2)`` keypoints, semavoid's pixel convention).
        query_sizes: name -> ``(W, H)`` of each query.
        matcher: matches a query's features against each map image's.
        camera: the queries' ``pycolmap.Camera``, or pinhole ``(fx, fy, cx, cy)`` in COLMAP's convention (as
            ``intrinsics.txt``), or None: the map's camera when all its cameras are alike, else (a map of estimated
            cameras) each query's focal length and radial distortion are estimated with its pose, from COLMAP's
            prior for an image without EXIF (reported as the query's ``camera``).
        truth: name -> ground-truth ``cam_from_world`` ``(R (3,3), t (3,))`` of the map images and of the queries;
            the map goes into the truth's frame by the Sim(3) of :func:`~semavoid.maps.stats.align_sim3`.
        thresholds: ``(position, rotation [deg])`` pairs of the recall.
        top_n: localise from the ``top_n`` map images with the most raw matches only (None: all).
        max_error: RANSAC's reprojection threshold [px] (COLMAP's mapper's ``abs_pose_max_error``).
        min_inliers: a pose with fewer RANSAC inliers is a failure (COLMAP's mapper's ``abs_pose_min_num_inliers``;
            200 random correspondences reach about 15 in a 192x144 image at 12 px).
        seed: RANSAC's random seed.

    Returns:
        ``queries`` (count), ``localized`` (fraction with a pose), ``queries_skipped`` (names of unusable queries:
        non-finite keypoints, a camera of another size; logged and counted as not localised) and ``per_query``:
        name -> ``success``, ``inliers``, ``correspondences``, ``matches``, ``map_images`` and, when localised,
        ``cam_from_world`` (``qw qx qy qz tx ty tz`` in the map's frame). With ``truth``: ``aligned`` (map images in
        the Sim(3)), ``localization@<pos>m,<rot>deg`` (the fraction of the queries with a ground truth within both,
        failures counted as wrong; NaN when fewer than 3 map images have one), ``query_rotation_error_median`` and
        ``query_position_error_median`` over the localised queries, whose reports get ``rotation_error`` [deg] and
        ``position_error``.

    Raises:
        ConfigError: bad ``camera``, ``top_n``, ``max_error`` or ``min_inliers``.
        DataError: ``map_features`` are not the map's, a query has no size, the matcher returns bad indices.
    """
    pycolmap = require_pycolmap()
    if max_error <= 0 or min_inliers < 1 or (top_n is not None and top_n < 1):
        raise ConfigError(f"need max_error > 0, min_inliers >= 1, top_n >= 1 or None; got {max_error}, "
                          f"{min_inliers}, {top_n}")  # fmt: skip
    camera = map_camera(rec, camera)
    missing = [q for q in query_features if q not in query_sizes]
    if missing:
        raise DataError(f"{len(missing)} queries have no (W, H) in query_sizes, e.g. {missing[0]}")
    options = pycolmap.AbsolutePoseEstimationOptions()
    options.ransac.max_error, options.ransac.random_seed = float(max_error), int(seed)
    options.estimate_focal_length = camera is None
    settings = _Settings(matcher, top_n, int(min_inliers), options, estimate_camera=camera is None)
    index = _map_images(rec, map_features)
    reports, poses = _localize_all(query_features, query_sizes, index, rec, camera, settings)
    n = len(reports)
    out: dict[str, Any] = {"queries": n, "localized": len(poses) / n if n else np.nan}
    if truth is not None:
        out.update(_truth_metrics(rec, truth, reports, poses, thresholds))
    out["queries_skipped"] = [q for q, r in reports.items() if "skipped" in r]
    out["per_query"] = reports
    log.info("localised %d of %d queries against %d map images", len(poses), n, len(index))
    return out
