"""semavoid's features and matches into a COLMAP database, then geometric verification and mapping, all by pycolmap.

The pixel convention changes here and nowhere else: semavoid puts pixel centres at integers, COLMAP at half
integers (its origin is the top-left corner of the top-left pixel), so keypoints enter the database shifted by
:data:`COLMAP_PIXEL_OFFSET`; intrinsics are COLMAP's throughout (:func:`colmap_intrinsics` converts a semavoid ``K``),
and :mod:`semavoid.maps.stats` shifts map coordinates back by the same constant before a mask lookup.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, DataError
from ..keypoints import COLMAP_PIXEL_OFFSET
from ..utils import require

log = logging.getLogger("semavoid.maps")

__all__ = [
    "COLMAP_PIXEL_OFFSET", "require_pycolmap", "colmap_intrinsics", "import_database", "verify_pairs", "verified_pairs",
    "run_mapper", "pipeline_options", "camera_mode", "reader_options",
]  # fmt: skip

CAMERA_MODES = ("auto", "single", "per_folder", "per_image")
MAPPERS = ("incremental", "global")


def require_pycolmap() -> Any:
    """The ``pycolmap`` module, or a one-line error naming the extra that installs it."""
    return require("pycolmap", "semavoid's maps (COLMAP's Python bindings)")


def camera_mode(name: str) -> Any:
    """pycolmap's ``CameraMode`` for ``auto | single | per_folder | per_image``."""
    if name not in CAMERA_MODES:
        raise ConfigError(f"unknown camera_mode {name!r}; valid: {', '.join(CAMERA_MODES)}")
    return getattr(require_pycolmap().CameraMode, name.upper())


def colmap_intrinsics(K: np.ndarray) -> tuple[float, float, float, float]:
    """COLMAP's pinhole ``(fx, fy, cx, cy)`` of a ``(3,3)`` ``K`` in semavoid's convention."""
    return float(K[0, 0]), float(K[1, 1]), float(K[0, 2]) + COLMAP_PIXEL_OFFSET, float(K[1, 2]) + COLMAP_PIXEL_OFFSET


def reader_options(intrinsics: Sequence[float] | None) -> Any:
    """Known pinhole intrinsics ``(fx, fy, cx, cy)`` in COLMAP's convention, or COLMAP's guess from the EXIF."""
    pycolmap = require_pycolmap()
    opts = pycolmap.ImageReaderOptions()
    if intrinsics is not None:
        opts.camera_model = "PINHOLE"
        opts.camera_params = ",".join(str(float(v)) for v in intrinsics)
    return opts


def import_database(
    database: Path,
    image_dir: Path,
    keypoints: Mapping[str, np.ndarray],
    matches: Mapping[tuple[str, str], np.ndarray],
    *,
    mode: str = "auto",
    intrinsics: Sequence[float] | None = None,
) -> dict[str, int]:
    """Create ``database`` with the images, their keypoints and the raw matches of each pair.

    Args:
        database: the ``.db`` file (replaced if it exists: it is a stage file rebuilt from features and matches).
        image_dir: the folder the image names are relative to (COLMAP reads each image's size from it).
        keypoints: image name -> ``(N,2)`` float32 ``(x, y)`` in semavoid's convention (pixel centres at integers).
        matches: ``(name0, name1)`` -> ``(M,2)`` int indices into the two images' keypoints.
        mode: how images share cameras, ``auto`` (by size and EXIF) | ``single`` | ``per_folder`` | ``per_image``.
        intrinsics: known pinhole ``(fx, fy, cx, cy)`` of every image in COLMAP's convention (as COLMAP's and hloc's
            camera files give them); None: COLMAP's guess.

    Returns:
        image name -> COLMAP image id.
    """
    pycolmap = require_pycolmap()
    if database.exists():
        database.unlink()
    names = list(keypoints)
    pycolmap.Database.open(database).close()  # import_images needs the file
    pycolmap.import_images(database, image_dir, camera_mode(mode), names, reader_options(intrinsics))
    with pycolmap.Database.open(database) as db:
        ids = {img.name: img.image_id for img in db.read_all_images()}
        missing = [n for n in names if n not in ids]
        if missing:
            raise DataError(f"COLMAP could not import {len(missing)} image(s) from {image_dir}, e.g. {missing[0]}")
        for name in names:
            kp = np.asarray(keypoints[name], np.float32)
            db.write_keypoints(ids[name], kp + np.float32(COLMAP_PIXEL_OFFSET))
        for (a, b), m in matches.items():
            if len(m):
                db.write_matches(ids[a], ids[b], np.ascontiguousarray(m, np.uint32))
    return ids


def verify_pairs(database: Path, pairs_file: Path, *, min_inliers: int = 15, max_error: float = 4.0) -> None:
    """COLMAP's geometric verification of the matched pairs (two-view geometries written into ``database``)."""
    pycolmap = require_pycolmap()
    opts = pycolmap.TwoViewGeometryOptions()
    opts.min_num_inliers = int(min_inliers)
    opts.ransac.max_error = float(max_error)
    pycolmap.verify_matches(database, pairs_file, opts)


def verified_pairs(database: Path) -> dict[tuple[str, str], int]:
    """Inlier count of every verified pair, by image names."""
    pycolmap = require_pycolmap()
    with pycolmap.Database.open(database) as db:
        names = {img.image_id: img.name for img in db.read_all_images()}
        pair_ids, geoms = db.read_two_view_geometries()
    out = {}
    for pid, g in zip(pair_ids, geoms):
        i0, i1 = pycolmap.pair_id_to_image_pair(pid)
        out[(names[i0], names[i1])] = len(g.inlier_matches)
    return out


# options semavoid sets itself, at any depth of the mapper's options: map.seed and the run's thread count
_OWNED = ("random_seed", "num_threads")


def _merge_checked(overrides: Mapping[str, Any], defaults: Mapping[str, Any], path: str = "") -> dict[str, Any]:
    """``overrides`` checked against the keys of an options object's ``todict()``, enum names turned into members;
    :data:`_OWNED` keys refused."""
    out = {}
    for key, value in overrides.items():
        where = f"map.mapper_options.{path}{key}"
        if key in _OWNED:
            raise ConfigError(f"{where} cannot be set: map.seed and the thread count set it")
        if key not in defaults:
            raise ConfigError(f"{where} is not a COLMAP option; valid keys here: {sorted(defaults)}")
        default = defaults[key]
        if isinstance(default, dict):
            if not isinstance(value, Mapping):
                raise ConfigError(f"{where} is a group of options: give a mapping, got {value!r}")
            value = _merge_checked(value, default, f"{path}{key}.")
        elif hasattr(type(default), "__members__"):  # a pybind11 enum: a member, or its name
            members = type(default).__members__
            name = value.name if isinstance(value, type(default)) else str(value)
            if name not in members:
                raise ConfigError(f"{where} must be one of {sorted(members)}, got {value!r}")
            value = members[name]
        out[key] = value
    return out


def _merge(opts: Any, overrides: Mapping[str, Any]) -> Any:
    """``opts`` with ``overrides`` checked (:func:`_merge_checked`) and merged in."""
    checked = _merge_checked(overrides, opts.todict())
    try:
        opts.mergedict(checked)
    except (TypeError, ValueError, AttributeError) as exc:  # pybind11's conversions: a value of the wrong type
        raise ConfigError(f"map.mapper_options {dict(overrides)}: {exc}") from None
    return opts


def pipeline_options(mapper: str, overrides: Mapping[str, Any] | None = None) -> Any:
    """pycolmap's options of ``mapper`` (``IncrementalPipelineOptions`` or ``GlobalPipelineOptions``) with
    ``overrides`` merged in: keys as the options' ``todict()`` names them, sub-options nested, enums by name, e.g.
    ``{"mapper": {"init_min_tri_angle": 24}, "min_model_size": 5}`` (hloc's ``mapper_options``).

    Raises:
        ConfigError: an unknown key (naming the valid ones beside it), a value of the wrong type, or
            ``random_seed`` / ``num_threads`` at any depth (``map.seed`` and the run's thread count set those).
    """
    pycolmap = require_pycolmap()
    if mapper not in MAPPERS:
        raise ConfigError(f"unknown mapper {mapper!r}; valid: {', '.join(MAPPERS)}")
    if mapper == "global" and not hasattr(pycolmap, "global_mapping"):
        raise ConfigError(f"mapper=global needs a pycolmap with global_mapping; {pycolmap.__version__} has none")
    opts = pycolmap.GlobalPipelineOptions() if mapper == "global" else pycolmap.IncrementalPipelineOptions()
    return _merge(opts, overrides or {})


def run_mapper(
    database: Path,
    image_dir: Path,
    out_dir: Path,
    *,
    mapper: str = "incremental",
    seed: int = 0,
    fixed_intrinsics: bool = False,
    num_threads: int = -1,
    options: Mapping[str, Any] | None = None,
) -> Any:
    """Map the verified database; the largest model (most images, then most points), or None when COLMAP
    reconstructs nothing.

    Args:
        mapper: ``incremental`` (COLMAP's mapper) or ``global`` (GLOMAP, where the installed pycolmap has it).
        seed: COLMAP's random seed (the incremental mapper still depends on the thread schedule).
        fixed_intrinsics: keep the imported intrinsics (known cameras) out of bundle adjustment.
        options: COLMAP's options of the mapper (:func:`pipeline_options`), applied last.
    """
    pycolmap = require_pycolmap()
    opts = pipeline_options(mapper)
    opts.random_seed, opts.num_threads = int(seed), int(num_threads)
    if fixed_intrinsics and mapper == "incremental":
        opts.ba_refine_focal_length = opts.ba_refine_principal_point = opts.ba_refine_extra_params = False
    elif fixed_intrinsics:  # GLOMAP's bundle adjustment
        ba = opts.mapper.bundle_adjustment
        ba.refine_focal_length = ba.refine_principal_point = ba.refine_extra_params = False
    if options:
        _merge(opts, options)
    out_dir.mkdir(parents=True, exist_ok=True)
    if mapper == "global":
        models = pycolmap.global_mapping(database, image_dir, out_dir, opts)
    else:
        models = pycolmap.incremental_mapping(database, image_dir, out_dir, opts)
    if not models:
        return None
    best = max(models.values(), key=lambda r: (r.num_reg_images(), r.num_points3D()))
    log.info("COLMAP made %d model(s); the largest registers %d images", len(models), best.num_reg_images())
    return best
