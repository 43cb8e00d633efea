"""A map's input folder: images, and optionally class masks, ground-truth poses, intrinsics and a query list.

Layout (what :func:`write_scene` writes for the embedded scene, and what a user's folder may hold)::

    root/images/<name>          the images (any format semavoid reads)
    root/masks/<stem>.png       optional label PNGs, one class per pixel value (``classes`` gives the values)
    root/poses.txt              optional ``name qw qx qy qz tx ty tz`` per line: COLMAP's cam_from_world (hloc's
                                format of query poses)
    root/intrinsics.txt         optional ``fx fy cx cy`` (one pinhole camera for every image, COLMAP's convention)
    root/queries.txt            optional names held out of the map (localisation queries)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..errors import DataError, MissingResourceError
from ..eval.relpose.trajectory import quaternion_to_matrix
from ..io.images import image_files
from ..masks.folder import FolderMaskSource
from .build import MapInputs
from .colmap import colmap_intrinsics, require_pycolmap
from .scene import MultiViewScene

__all__ = ["MapFolder", "read_map_folder", "write_scene", "read_poses"]


@dataclass
class MapFolder:
    """What :func:`read_map_folder` found: the mapped images' inputs and the held-out queries."""

    inputs: MapInputs
    queries: list[str]


def write_scene(scene: MultiViewScene, root: str | Path) -> Path:
    """Write ``scene`` in the map-folder layout (labels: 1 = person, 2 = car); returns ``root``."""
    root = Path(root)
    (root / "images").mkdir(parents=True, exist_ok=True)
    (root / "masks").mkdir(exist_ok=True)
    pycolmap = require_pycolmap()
    lines = []
    for name, image, labels, R, t in zip(scene.names, scene.images, scene.labels, scene.rotations, scene.translations):
        cv2.imwrite(str(root / "images" / name), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(root / "masks" / f"{Path(name).stem}.png"), labels)
        qx, qy, qz, qw = pycolmap.Rotation3d(np.asarray(R, float)).quat
        lines.append(f"{name} {qw:.12g} {qx:.12g} {qy:.12g} {qz:.12g} " + " ".join(f"{v:.12g}" for v in t))
    (root / "poses.txt").write_text("\n".join(lines) + "\n")
    (root / "intrinsics.txt").write_text(" ".join(f"{v:.12g}" for v in colmap_intrinsics(scene.K)) + "\n")
    queries = [n for n, q in zip(scene.names, scene.is_query) if q]
    (root / "queries.txt").write_text("".join(f"{n}\n" for n in queries))
    return root


def read_poses(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``name -> (R, t)`` (cam_from_world) of a ``name qw qx qy qz tx ty tz`` file."""
    out = {}
    for no, line in enumerate(path.read_text().splitlines(), 1):
        tok = line.split()
        if not tok or tok[0].startswith("#"):
            continue
        if len(tok) != 8:
            raise DataError(f"{path}:{no}: expected 'name qw qx qy qz tx ty tz', got {len(tok)} values")
        qw, qx, qy, qz, *t = (float(v) for v in tok[1:])
        out[tok[0]] = (quaternion_to_matrix(np.array([qx, qy, qz, qw])), np.array(t))
    return out


def _masks(root: Path, names: Sequence[str], classes: Mapping[str, int], avoid: Sequence[str]) -> dict:
    """name -> bool mask of the avoided classes, for every image with a label PNG."""
    if not (root / "masks").is_dir() or not avoid:
        return {}
    source = FolderMaskSource(root / "masks", classes, avoid)
    out = {}
    for name in names:
        path = source.path_for({"name": name})
        if path.is_file():
            labels = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if labels is None:
                raise DataError(f"unreadable mask file {path}")
            out[name] = source(
                {"name": name, "height": labels.shape[0], "width": labels.shape[1]}
            )  # the mask source's own union, dilation and checks
    return out


def read_map_folder(
    root: str | Path,
    *,
    classes: Mapping[str, int] | None = None,
    avoid: Sequence[str] = ("person",),
    thresholds: Sequence[tuple[float, float]] = (),
) -> MapFolder:
    """The inputs of a map folder (see the module docstring); the images are ``root/images`` or, without that
    sub-folder, ``root`` itself (masks, poses and intrinsics are then absent)."""
    root = Path(root)
    if not root.is_dir():
        raise MissingResourceError(f"image folder not found: {root}")
    image_dir = root / "images" if (root / "images").is_dir() else root
    names = [p.relative_to(image_dir).as_posix() for p in image_files(image_dir)]
    if not names:
        raise MissingResourceError(f"no images in {image_dir}")
    queries = (root / "queries.txt").read_text().split() if (root / "queries.txt").is_file() else []
    mapped = [n for n in names if n not in set(queries)]
    intr = None
    if (root / "intrinsics.txt").is_file():
        intr = [float(v) for v in (root / "intrinsics.txt").read_text().split()]
        if len(intr) != 4:
            raise DataError(f"{root / 'intrinsics.txt'}: expected 'fx fy cx cy', got {len(intr)} values")
    truth = read_poses(root / "poses.txt") if (root / "poses.txt").is_file() else {}
    masks = _masks(root, names, classes or {"person": 1, "car": 2}, avoid)
    inputs = MapInputs(image_dir, mapped, masks, truth, intr, thresholds, [q for q in queries if q in names])
    return MapFolder(inputs, inputs.queries)
