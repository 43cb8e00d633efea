"""The descriptors a map keeps: one per 3D point (InvSfM's maps), or each view's own observation, optionally with the
point's colour (COLMAP stores an RGB colour with every point)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..features import Features

__all__ = ["MODES", "point_descriptors", "with_colour"]

MODES = ("mean", "observation")


def _unit(d: np.ndarray) -> np.ndarray:
    return d / max(float(np.linalg.norm(d)), 1e-12)


def point_descriptors(
    rec: Any, features: Mapping[str, Features], mode: str = "mean", image_name: str | None = None
) -> dict[int, np.ndarray]:
    """One descriptor per 3D point of the map.

    Args:
        rec: the ``pycolmap.Reconstruction``.
        features: image name -> :class:`Features` of the map's images (``(D,N)`` descriptors, taken as floats).
        mode: ``mean``: the L2-normalised mean of the descriptors of the point's track (one descriptor per point, as
            InvSfM's maps); ``observation``: the L2-normalised descriptor of ``image_name``'s own observation of the
            point where it has one, the ``mean`` elsewhere.
        image_name: the audited view (``observation`` only).

    Returns:
        point3D id -> float32 ``(D,)`` of unit norm; points whose observations are all missing from ``features``
        are left out.
    """
    if mode not in MODES:
        raise ConfigError(f"descriptor mode must be one of {list(MODES)}, got {mode!r}")
    if mode == "observation" and image_name is None:
        raise ConfigError("mode='observation' needs image_name, the view whose observations are used")
    names = {im.image_id: im.name for im in rec.images.values()}
    out = {}
    for pid, point in rec.points3D.items():
        own, track = None, []
        for el in point.track.elements:
            name = names.get(el.image_id)
            if name not in features:
                continue
            d = np.asarray(features[name].descriptors[:, el.point2D_idx], np.float32)
            track.append(d)
            own = d if name == image_name else own
        if track:
            out[pid] = _unit(own if mode == "observation" and own is not None else np.mean(track, 0))
    return out


def with_colour(rec: Any, descriptors_of_point: Mapping[int, np.ndarray]) -> dict[int, np.ndarray]:
    """Each point's descriptor ``(D,)`` followed by the RGB colour COLMAP stored for it, in [0, 1]: ``(D + 3,)``."""
    return {
        pid: np.concatenate([d, np.asarray(rec.points3D[pid].color, np.float32) / 255]).astype(np.float32)
        for pid, d in descriptors_of_point.items()
    }
