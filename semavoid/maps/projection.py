"""A map's views as an attacker sees them: the map's 3D points visible in a view, projected with their descriptors.

For one view, the points visible in it are projected with the view's pose and camera, and their descriptors written
at the projected pixels: the same sparse feature image the privacy benchmark's attacker reads
(:func:`semavoid.privacy.sparse.sparse_feature_image`). Visibility: ``observed`` projects the points the view
observes, an exact visibility (InvSfM's VisibNet only estimates it); ``in_view`` every point in front of the camera
and inside the image, occluded ones too. Descriptors: :mod:`semavoid.maps.descriptors`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import h5py
import numpy as np
from torch import Tensor

from ..errors import ConfigError, DataError
from ..features import Features
from ..features.h5 import read_features
from ..io.images import read_rgb
from ..privacy.inversion import AttackSample
from ..privacy.sparse import sparse_feature_image
from .colmap import COLMAP_PIXEL_OFFSET, require_pycolmap
from .descriptors import point_descriptors, with_colour
from .folder import read_map_folder

__all__ = ["VISIBILITY", "MapViews", "map_views", "read_map", "map_view_features", "map_sparse_input", "view_samples"]

VISIBILITY = ("observed", "in_view")


@dataclass
class MapViews:
    """A map and the views it was made from.

    Attributes:
        rec: the ``pycolmap.Reconstruction``.
        features: image name -> the :class:`Features` the map was built from (keypoint ``i`` is COLMAP's
            ``point2D_idx`` ``i``).
        images: image name -> ``(H,W,3)`` uint8 RGB.
        masks: image name -> bool ``(H,W)`` class mask (views without one count as having no class pixels).
    """

    rec: Any
    features: Mapping[str, Features]
    images: Mapping[str, np.ndarray]
    masks: Mapping[str, np.ndarray]


def map_views(
    rec: Any, features: Mapping[str, Features], image_dir: str | Path, masks: Mapping[str, np.ndarray]
) -> MapViews:
    """The registered views of ``rec`` with their features, their images read from ``image_dir`` and their masks.

    Raises:
        DataError: a registered view's image is missing or unreadable, or has no features.
    """
    names = sorted(im.name for im in rec.images.values() if im.has_pose)
    images = {}
    for n in names:
        image = read_rgb(Path(image_dir) / n)
        if image is None:
            raise DataError(f"{Path(image_dir) / n}: the map's image is missing or unreadable")
        if n not in features:
            raise DataError(f"{n}: a registered image of the map without features")
        images[n] = image
    return MapViews(rec, {n: features[n] for n in names}, images, {n: masks[n] for n in names if n in masks})


def read_map(map_dir: str | Path, folder: str | Path, avoid: Sequence[str] = ("person",)) -> MapViews:
    """The map ``semavoid-map`` wrote into ``map_dir`` (``sparse/0``, ``features.h5``) with the images and masks
    of its input map folder ``folder``, for the registered views."""
    rec = require_pycolmap().Reconstruction(Path(map_dir) / "sparse" / "0")
    inputs = read_map_folder(folder, avoid=avoid).inputs
    names = sorted(im.name for im in rec.images.values() if im.has_pose)
    with h5py.File(Path(map_dir) / "features.h5", "r") as f:
        features = {n: read_features(f[n]) for n in names if n in f}
    return map_views(rec, features, inputs.image_dir, inputs.masks)


def map_view_features(
    rec: Any,
    image_name: str,
    descriptors_of_point: Mapping[int, np.ndarray],
    size: tuple[int, int],
    visibility: str = "observed",
    max_points: int | None = None,
) -> Features:
    """The map's points visible in one view, projected as keypoints of a ``size`` image.

    Args:
        rec: the ``pycolmap.Reconstruction``; ``image_name`` must be registered in it.
        descriptors_of_point: point3D id -> ``(D,)`` (see :func:`point_descriptors`); points without one are not
            projected.
        size: ``(H, W)`` of the output; the view's camera is rescaled to it.
        visibility: ``observed`` (the points the view observes) or ``in_view`` (every point projecting inside).
        max_points: keep the points of the longest tracks only.

    Returns:
        :class:`Features`: ``(N,2)`` keypoints in semavoid's pixel convention, scores = track lengths (longer
        first: where two points share a pixel of the sparse image, the longer track wins), ``(D,N)`` descriptors.
    """
    if visibility not in VISIBILITY:
        raise ConfigError(f"visibility must be one of {list(VISIBILITY)}, got {visibility!r}")
    image = rec.find_image_with_name(image_name)
    if image is None or not image.has_pose:
        raise DataError(f"{image_name} is not a registered image of the map")
    h, w = size
    scale = np.array([w / image.camera.width, h / image.camera.height])
    observed = {p.point3D_id for p in image.points2D if p.has_point3D()}
    ids = observed if visibility == "observed" else rec.point3D_ids()
    kps, scores, descs = [], [], []
    for pid in sorted(i for i in ids if i in descriptors_of_point):
        uv = image.project_point(rec.points3D[pid].xyz)
        if uv is None:  # behind the camera
            continue
        xy = np.asarray(uv, float).ravel() * scale - COLMAP_PIXEL_OFFSET  # COLMAP's corner origin scales
        if -0.5 <= xy[0] < w - 0.5 and -0.5 <= xy[1] < h - 0.5:
            kps.append(xy)
            scores.append(rec.points3D[pid].track.length())
            descs.append(descriptors_of_point[pid])
    dim = len(next(iter(descriptors_of_point.values()))) if descriptors_of_point else 0
    kp = np.asarray(kps, np.float32).reshape(-1, 2)
    desc = np.asarray(descs, np.float32).reshape(-1, dim).T
    return Features.sorted(kp, np.asarray(scores, np.float32), desc, max_points or len(kp))


def map_sparse_input(
    rec: Any,
    image_name: str,
    descriptors_of_point: Mapping[int, np.ndarray],
    size: tuple[int, int],
    visibility: str = "observed",
    max_points: int | None = None,
) -> Tensor:
    """The attacker's input for one view of a map: :func:`map_view_features` through the privacy benchmark's
    :func:`~semavoid.privacy.sparse.sparse_feature_image`.

    Returns:
        float32 ``(D + 1, H, W)``: each projected point's descriptor at its pixel, an occupancy channel, zeros
        elsewhere.
    """
    f = map_view_features(rec, image_name, descriptors_of_point, size, visibility, max_points)
    return sparse_feature_image(f.keypoints, f.descriptors, *size)


def view_samples(
    views: MapViews,
    mode: str,
    size: tuple[int, int] | None,
    visibility: str,
    max_points: int | None,
    colour: bool = False,
) -> list[AttackSample]:
    """One attack sample per view of the map: its projected points (:func:`map_view_features` of the points'
    ``mode`` descriptors, with their colour if ``colour``), its image and its class mask, resized to ``size``
    (None: the view's own size)."""
    shared = point_descriptors(views.rec, views.features) if mode == "mean" else None
    shared = with_colour(views.rec, shared) if colour and shared is not None else shared
    out = []
    for name in sorted(views.images):
        image = views.images[name]
        hw = tuple(size) if size is not None else image.shape[:2]
        if shared is None:
            descs = point_descriptors(views.rec, views.features, mode, name)
            descs = with_colour(views.rec, descs) if colour else descs
        else:
            descs = shared
        feats = map_view_features(views.rec, name, descs, hw, visibility, max_points)
        mask = np.asarray(views.masks.get(name, np.zeros(image.shape[:2], bool)), bool)
        if hw != image.shape[:2]:
            image = cv2.resize(image, hw[::-1], interpolation=cv2.INTER_AREA)
            mask = cv2.resize(mask.astype(np.uint8), hw[::-1], interpolation=cv2.INTER_NEAREST).astype(bool)
        out.append(AttackSample(name, feats, image, mask))
    return out
