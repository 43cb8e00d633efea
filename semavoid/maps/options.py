"""What a map is made from and how: the images and what is known about them (:class:`MapInputs`), and the
options of ``semavoid-map``'s ``map`` section and of ``+benchmark=sfm``'s (:class:`MapOptions`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from . import colmap

__all__ = ["MapOptions", "MapInputs"]


@dataclass
class MapOptions:
    """How a map is made (the ``map`` options of ``semavoid-map`` and of ``+benchmark=sfm``).

    Attributes:
        pairs: ``exhaustive`` | ``sequential`` | ``file``.
        window: images after each one that ``sequential`` pairs it with.
        pairs_file: hloc pairs file of ``pairs=file``.
        camera_mode: ``auto`` | ``single`` | ``per_folder`` | ``per_image`` (how images share a camera).
        mapper: ``incremental`` | ``global``.
        min_inliers: verified inliers a pair needs.
        ransac_max_error: verification threshold [px].
        seed: COLMAP's random seed.
        overwrite: replace a finished map in the output folder.
        mapper_options: COLMAP's options of the mapper, nested as pycolmap's ``todict()`` names them (e.g.
            ``{mapper: {init_min_tri_angle: 24}}``; :func:`~semavoid.maps.colmap.pipeline_options`); None: COLMAP's.
        attempts: mappings of the verified database (seeds ``seed``, ``seed + 1000``, ...); the map is the one that
            registers the most images, then holds the most points (COLMAP's incremental mapper is not deterministic,
            and a bad initial pair can fold a map or leave most images out).
    """

    pairs: str = "exhaustive"
    window: int = 5
    pairs_file: str = ""
    camera_mode: str = "auto"
    mapper: str = "incremental"
    min_inliers: int = 15
    ransac_max_error: float = 4.0
    seed: int = 0
    overwrite: bool = False
    mapper_options: dict[str, Any] | None = None
    attempts: int = 1

    def __post_init__(self) -> None:
        if self.pairs not in ("exhaustive", "sequential", "file"):
            raise ConfigError(f"map.pairs must be exhaustive, sequential or file, got {self.pairs!r}")
        if self.camera_mode not in colmap.CAMERA_MODES:
            raise ConfigError(f"map.camera_mode must be one of {list(colmap.CAMERA_MODES)}, got {self.camera_mode!r}")
        if self.mapper not in colmap.MAPPERS:
            raise ConfigError(f"map.mapper must be one of {list(colmap.MAPPERS)}, got {self.mapper!r}")
        if self.window < 1 or self.min_inliers < 1 or self.attempts < 1 or self.ransac_max_error <= 0:
            raise ConfigError("map.window, map.min_inliers and map.attempts must be >= 1, map.ransac_max_error > 0")
        if self.mapper_options:  # a typo fails here, before any feature is extracted
            colmap.pipeline_options(self.mapper, self.mapper_options)


@dataclass
class MapInputs:
    """The images of a map and what is known about them.

    Attributes:
        image_dir: folder the names are relative to.
        names: the images to map.
        masks: name -> bool ``(H,W)`` class mask (optional; counts points on the class, feeds ``+SN``).
        truth: name -> ground-truth ``cam_from_world`` ``(R, t)`` (optional; pose errors).
        intrinsics: known pinhole ``(fx, fy, cx, cy)`` of every image in COLMAP's convention, kept fixed.
        thresholds: ``(position, rotation [deg])`` pairs of the pose accuracy.
        queries: held-out images (features extracted, never mapped; localised against the map).
    """

    image_dir: Path
    names: list[str]
    masks: Mapping[str, np.ndarray] = field(default_factory=dict)
    truth: Mapping[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    intrinsics: Sequence[float] | None = None
    thresholds: Sequence[tuple[float, float]] = ()
    queries: list[str] = field(default_factory=list)
