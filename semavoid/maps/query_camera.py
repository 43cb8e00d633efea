"""The camera a query is localised with: given, the map's own, or estimated with the query's pose."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import ConfigError, DataError
from .colmap import require_pycolmap

log = logging.getLogger("semavoid.maps")

__all__ = ["map_camera", "query_camera", "bogus_camera"]

# COLMAP's mapper refuses such a camera for a new image (IncrementalMapperOptions: min/max_focal_length_ratio,
# max_extra_param); an estimated query camera beyond them is a failed localisation
_FOCAL_RATIO = (0.1, 10.0)
_MAX_EXTRA_PARAM = 1.0


def bogus_camera(camera: Any) -> bool:
    """Whether an estimated ``pycolmap.Camera`` is outside what COLMAP's mapper accepts."""
    return bool(camera.has_bogus_params(*_FOCAL_RATIO, _MAX_EXTRA_PARAM))


# COLMAP's focal length prior of an image without EXIF (ImageReaderOptions.default_focal_length_factor)
_FOCAL_PRIOR = 1.2


def query_camera(camera: Any, size: tuple[int, int]) -> Any:
    """A ``pycolmap.Camera`` of a query of ``size``; a camera of another size is a :class:`DataError`. ``camera``
    None: COLMAP's guess for an image it knows nothing of (``SIMPLE_RADIAL``, focal length 1.2 x the long side,
    centred), whose focal length and distortion the pose estimation then refines."""
    pycolmap = require_pycolmap()
    if camera is None:
        w, h = size
        return pycolmap.Camera(
            model="SIMPLE_RADIAL", width=w, height=h, params=[_FOCAL_PRIOR * max(w, h), w / 2, h / 2, 0.0]
        )
    if isinstance(camera, pycolmap.Camera):
        if (camera.width, camera.height) != tuple(size):
            raise DataError(f"{size[0]}x{size[1]} query, {camera.width}x{camera.height} camera")
        return camera
    return pycolmap.Camera(model="PINHOLE", width=size[0], height=size[1], params=[float(v) for v in camera])


def map_camera(rec: Any, camera: Any) -> Any:
    """``camera`` checked: a ``pycolmap.Camera``, 4 pinhole intrinsics, or (None) the map's camera if all are alike,
    else None: each query's camera is estimated."""
    pycolmap = require_pycolmap()
    if camera is None:
        cams = list(rec.cameras.values())
        # COLMAP's camera_mode=auto gives each image a camera of its own, all alike when the intrinsics were known
        if cams and all(c.model == cams[0].model and np.array_equal(c.params, cams[0].params) for c in cams):
            return cams[0]
        log.info("the map's %d cameras differ and the queries' is not given: each query's focal length and "
                 "distortion are estimated with its pose", len(cams))  # fmt: skip
        return None
    if isinstance(camera, pycolmap.Camera):
        return camera
    params = np.asarray(camera, float).ravel() if isinstance(camera, Sequence | np.ndarray) else np.zeros(0)
    if len(params) != 4 or not np.isfinite(params).all() or min(params[:2]) <= 0:
        raise ConfigError(f"the queries' camera must be a pycolmap.Camera or pinhole (fx, fy, cx, cy), got {camera!r}")
    return tuple(float(v) for v in params)
