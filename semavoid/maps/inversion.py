"""Map inversion, InvSfM's threat model (Pittaluga et al., CVPR 2019): an attacker holding a map reconstructs its views.

A map stores 3D points with descriptors. For one view, the points visible in it are projected with the view's pose
and camera, and their descriptors written at the projected pixels: the same sparse feature image the privacy
benchmark's attacker reads (:func:`semavoid.privacy.sparse.sparse_feature_image`). The attacker is that benchmark's
U-Net (:func:`semavoid.privacy.attack.train_attack`), trained on views of maps of *other* scenes, then applied to
the audited map; its error inside the class masks vs elsewhere says how much of the class the map gives away.

Descriptor per point: InvSfM's maps keep one descriptor per 3D point, so ``mean`` (the default) stores the
L2-normalised mean of the track's descriptors; ``observation`` gives each view its own keypoint's descriptor where
it observes the point (a map that keeps every observation), the mean elsewhere. Visibility: ``observed`` projects
the points the view observes, an exact visibility (InvSfM's VisibNet only estimates it); ``in_view`` every point
in front of the camera and inside the image, occluded ones too. Colour: COLMAP's maps also store each point's RGB
(``points3D.bin``), which InvSfM's strongest attacker reads beside the descriptor; ``colour=True`` appends it.
"""

from __future__ import annotations

import hashlib
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import h5py
import numpy as np
import torch
from torch import Tensor

from ..errors import ConfigError, DataError
from ..features import Features
from ..features.h5 import read_features
from ..io.images import read_rgb
from ..privacy.attack import train_attack
from ..privacy.config import AttackConfig
from ..privacy.inversion import AttackSample, SparseFeatureDataset
from ..privacy.metrics import feature_leakage, masked_fidelity
from ..privacy.sparse import sparse_feature_image
from .colmap import COLMAP_PIXEL_OFFSET, require_pycolmap
from .descriptors import point_descriptors, with_colour
from .folder import read_map_folder

__all__ = [
    "MapViews", "read_map", "point_descriptors", "with_colour", "map_view_features", "map_sparse_input", "invert_map",
    "invert_maps",
]  # fmt: skip

VISIBILITY = ("observed", "in_view")
PER_VIEW = ("mae_in", "mae_out", "psnr_in", "psnr_out", "ssim_in", "ssim_out", "error_ratio")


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


def read_map(map_dir: str | Path, folder: str | Path, avoid: Sequence[str] = ("person",)) -> MapViews:
    """The map ``semavoid-map`` wrote into ``map_dir`` (``sparse/0``, ``features.h5``) with the images and masks
    of its input map folder ``folder``, for the registered views."""
    rec = require_pycolmap().Reconstruction(Path(map_dir) / "sparse" / "0")
    inputs = read_map_folder(folder, avoid=avoid).inputs
    names = sorted(im.name for im in rec.images.values() if im.has_pose)
    with h5py.File(Path(map_dir) / "features.h5", "r") as f:
        features = {n: read_features(f[n]) for n in names}
    images = {}
    for n in names:
        image = read_rgb(inputs.image_dir / n)
        if image is None:
            raise DataError(f"{inputs.image_dir / n}: the map's image is missing or unreadable")
        images[n] = image
    return MapViews(rec, features, images, {n: inputs.masks[n] for n in names if n in inputs.masks})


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


def _view_samples(
    views: MapViews,
    mode: str,
    size: tuple[int, int] | None,
    visibility: str,
    max_points: int | None,
    colour: bool = False,
) -> list[AttackSample]:
    """One sample per view of the map: its projected points, its image and mask (resized to ``size``)."""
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


def _check_samples(train: Sequence[AttackSample], audit: Sequence[AttackSample], depth: int) -> None:
    """The attacker never sees an audited image, and every view has one size the U-Net takes."""
    digest = lambda s: hashlib.sha1(np.ascontiguousarray(s.image).tobytes()).hexdigest()  # noqa: E731
    if {digest(s) for s in train} & {digest(s) for s in audit}:
        raise DataError("an audited view is also among the attacker's training views: train on maps of other scenes")
    shapes = {s.image.shape[:2] for s in (*train, *audit)}
    if len(shapes) > 1:
        raise ConfigError(f"the views have several sizes {sorted(shapes)}: give size=(H, W)")
    h, w = shapes.pop()
    if h % 2**depth or w % 2**depth:
        raise ConfigError(f"the attacker's U-Net (depth {depth}) needs sides multiple of {2**depth}, got {h}x{w}")


def _audit(model: Any, data: SparseFeatureDataset) -> list[dict[str, Any]]:
    """Per audited view: its fidelity inside / outside the class mask and the share of its points on the class."""
    rows = []
    with torch.no_grad():
        for i, s in enumerate(data.samples):
            item = data[i]
            recon = model(item["features"][None])[0]
            row = {"image": s.name, "points": len(s.features)}
            row |= masked_fidelity(recon, item["image"], item["mask"])
            row["points_in_mask"] = feature_leakage(s.features.keypoints, s.features.descriptors, s.mask)[
                "keypoints_in_mask"
            ]
            rows.append(row)
    return rows


def invert_maps(
    audited: Mapping[str, MapViews | Sequence[MapViews]],
    attack_maps: Sequence[MapViews],
    *,
    mode: str = "mean",
    visibility: str = "observed",
    size: tuple[int, int] | None = None,
    max_points: int | None = None,
    colour: bool = False,
    steps: int = 200,
    batch_size: int = 4,
    lr: float = 2e-3,
    base_channels: int = 16,
    depth: int = 3,
    seed: int = 0,
) -> dict[str, dict[str, Any]]:
    """Train the privacy benchmark's attacker once on the views of ``attack_maps`` (maps of other scenes), then
    reconstruct every view of each audited group from its map alone.

    The paper's protocol is one attacker trained on the original detector's features and applied to every method:
    ``attack_maps`` made with the teacher, ``audited`` ``{"teacher": ..., "student": ...}``. An attacker trained on
    each method's own maps (one call per method) is the adaptive protocol.

    Args:
        audited: label -> the map under audit (with its views' class masks) or several maps; the means of a label
            are over all its views.
        attack_maps: the attacker's training maps; none may hold an audited image.
        mode, visibility, max_points: the points and descriptors of each view (:func:`point_descriptors`,
            :func:`map_view_features`).
        colour: also give the attacker each point's RGB colour (:func:`with_colour`), as COLMAP stores it.
        size: ``(H, W)`` every view is inverted at (None: the views' own size); sides multiple of ``2**depth``.
        steps, batch_size, lr, base_channels, depth, seed: the attacker's training (AdamW, L1 at every scale).

    Returns:
        label -> means over its views of ``mae_in``, ``mae_out``, ``psnr_in``, ``psnr_out``, ``ssim_in``,
        ``ssim_out`` (inside / outside the class masks) and ``error_ratio`` (per view ``mae_in / mae_out``; views
        without class pixels left out), ``points`` and ``points_in_mask`` (projected points per view and their
        share on the class), ``views``, ``attack_views``, ``descriptor_scale`` and ``per_view`` (one row per view,
        ``map``: the index of its map in the label's sequence).
    """
    if not attack_maps:
        raise ConfigError("map inversion needs at least one map of another scene to train the attacker on")
    views = lambda m: _view_samples(m, mode, size, visibility, max_points, colour)  # noqa: E731
    train_s = [s for m in attack_maps for s in views(m)]
    groups = {k: [v] if isinstance(v, MapViews) else list(v) for k, v in audited.items()}
    per_map = {k: [views(m) for m in maps] for k, maps in groups.items()}
    _check_samples(train_s, [s for maps in per_map.values() for samples in maps for s in samples], depth)
    scale = SparseFeatureDataset.scale_for(train_s)  # the attacker's scale, applied unchanged to the audited maps
    conf = AttackConfig(steps=steps, batch_size=batch_size, lr=lr, base_channels=base_channels, depth=depth,
                        seed=seed, reuse_attack=False)  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        model = train_attack(SparseFeatureDataset(train_s, scale), conf, Path(tmp) / "attack.ckpt", "", None)
    out = {}
    for label, maps in per_map.items():
        rows = _audit(model, SparseFeatureDataset([s for samples in maps for s in samples], scale))
        for row, index in zip(rows, [i for i, samples in enumerate(maps) for _ in samples]):
            row["map"] = index
        out[label] = _means(rows) | {"views": len(rows), "attack_views": len(train_s), "descriptor_scale": scale,
                                     "per_view": rows}  # fmt: skip
    return out


def _means(rows: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    out = {}
    for key in (*PER_VIEW, "points", "points_in_mask"):
        vals = np.array([r[key] for r in rows], float)
        out[key] = float(np.nanmean(vals)) if np.isfinite(vals).any() else float("nan")
    return out


def invert_map(
    audited: MapViews | Sequence[MapViews], attack_maps: Sequence[MapViews], **options: Any
) -> dict[str, Any]:
    """:func:`invert_maps` of one audited map (or several, means over all their views): its figures."""
    return invert_maps({"audited": audited}, attack_maps, **options)["audited"]
