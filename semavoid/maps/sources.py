"""Where the images of ``+benchmark=sfm`` come from: the embedded courtyard, a map folder, or a TUM sequence."""

from __future__ import annotations

import json
import logging
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..eval.relpose.trajectory import read_frame_poses
from .build import MapInputs
from .colmap import colmap_intrinsics
from .folder import read_map_folder, write_scene
from .scene import MultiViewConfig, render_multiview_scene

log = logging.getLogger("semavoid.maps")

__all__ = ["SOURCES", "synthetic_inputs", "folder_inputs", "tum_inputs"]

SOURCES = ("synthetic", "folder", "tum")
_SCENE_STAMP = "scene.json"


def synthetic_inputs(root: Path, seed: int, cfg: MultiViewConfig, thresholds, avoid) -> MapInputs:
    """The courtyard of ``seed`` in ``root`` (rendered once: a re-run reuses the files, so cached features stay
    valid), as map inputs with its exact masks, poses, intrinsics and queries."""
    stamp = {"seed": seed, **asdict(cfg)}
    if not (root / _SCENE_STAMP).is_file() or json.loads((root / _SCENE_STAMP).read_text()) != stamp:
        log.info("rendering the courtyard (seed %d, %d views, %d queries)", seed, cfg.views, cfg.queries)
        write_scene(render_multiview_scene(seed, cfg), root)
        (root / _SCENE_STAMP).write_text(json.dumps(stamp))
    return folder_inputs(root, {"person": 1, "car": 2}, avoid, thresholds)


def folder_inputs(root: Path, classes, avoid, thresholds) -> MapInputs:
    """A map folder (``images/``, optional ``masks/``, ``poses.txt``, ``intrinsics.txt``, ``queries.txt``)."""
    return read_map_folder(root, classes=classes, avoid=avoid, thresholds=thresholds).inputs


def tum_inputs(root: Path, trajectory: str, intrinsics, step: int, queries: int, thresholds) -> MapInputs:
    """Every ``step``-th frame of a TUM RGB-D / Wild-SLAM sequence (``root/rgb`` and its TUM ``groundtruth.txt``, or
    ``trajectory``); ``queries`` of the frames half-way between mapped ones are held out for localisation.

    The trajectory is camera-to-world; the map's ground truth is its inverse. TUM's published intrinsics are in
    semavoid's convention (``[fx, fy, cx, cy]``, as the relative-pose benchmark reads them): COLMAP's adds 0.5.
    """
    frames = root / "rgb" if (root / "rgb").is_dir() else root
    traj = Path(trajectory) if trajectory else root / "groundtruth.txt"
    if intrinsics is None or len(intrinsics) != 4:
        raise ConfigError(f"benchmark.source=tum needs benchmark.intrinsics=[fx, fy, cx, cy], got {intrinsics}")
    if step < 1:
        raise ConfigError(f"benchmark.tum_step must be >= 1, got {step}")
    matched = read_frame_poses(frames, traj)
    mapped = matched[::step]
    between = matched[step // 2 :: step][:-1] if step > 1 else []
    chosen = between[:: max(len(between) // max(queries, 1), 1)][:queries] if queries else []
    truth = {}
    for f, T_wc in mapped + chosen:
        T_cw = np.linalg.inv(T_wc)
        truth[f.name] = (T_cw[:3, :3], T_cw[:3, 3])
    fx, fy, cx, cy = (float(v) for v in intrinsics)
    intr = colmap_intrinsics(np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]]))
    return MapInputs(frames, [f.name for f, _ in mapped], {}, truth, intr, thresholds, [f.name for f, _ in chosen])
