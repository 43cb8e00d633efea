"""Pictures of a map: a top view of its points and cameras (points observed on the class in red), and per-image
overlays of the observations and where the map reprojects them."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..viz import draw_keypoints, overlay_grid
from .colmap import COLMAP_PIXEL_OFFSET

__all__ = ["top_view", "reprojection_overlays"]


def _ground_axes(rec: Any) -> np.ndarray:
    """``(2,3)`` axes of the plane seen from above: orthogonal to the cameras' mean "up" (minus image rows)."""
    downs = np.array([im.cam_from_world().rotation.matrix()[1] for im in rec.images.values() if im.has_pose])
    up = -downs.mean(0)
    up /= np.linalg.norm(up)
    ref = np.array([1.0, 0, 0]) if abs(up[0]) < 0.9 else np.array([0, 1.0, 0])
    a = np.cross(up, ref)
    a /= np.linalg.norm(a)
    return np.stack([a, np.cross(up, a)])


def top_view(rec: Any, on_class: set[int], path: Path, title: str = "") -> None:
    """Write a PNG top view of ``rec``: points (grey; red when in ``on_class``, point3D ids) and camera centres."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    axes = _ground_axes(rec)
    ids = list(rec.points3D)
    xyz = np.array([rec.points3D[i].xyz for i in ids]).reshape(-1, 3) @ axes.T
    red = np.array([i in on_class for i in ids], bool)
    cams = np.array([im.projection_center() for im in rec.images.values() if im.has_pose]) @ axes.T
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.scatter(xyz[~red, 0], xyz[~red, 1], s=2, c="0.5", label="points")
    ax.scatter(xyz[red, 0], xyz[red, 1], s=4, c="red", label=f"observed on the class ({int(red.sum())})")
    ax.scatter(cams[:, 0], cams[:, 1], s=25, marker="^", c="tab:blue", label="cameras")
    if len(xyz):  # a few far points (small triangulation angles) would shrink the map to a dot
        both = np.concatenate([np.percentile(xyz, [2, 98], axis=0), cams])
        lo, hi = both.min(0), both.max(0)
        pad = 0.05 * (hi - lo).max()
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_title(title or f"{len(ids)} points, {len(cams)} cameras")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# an overlay tile's long side: small views are drawn twice as large, photos shrunk to about this many pixels
_TILE = 640


def reprojection_overlays(
    rec: Any, image_dir: Path, masks: Mapping[str, np.ndarray], path: Path, count: int = 4
) -> None:
    """Write a PNG grid: for ``count`` registered images, the observations of map points (yellow) and their
    reprojections (cyan); class masks tinted red. Images of any size: each tile is drawn at twice the size of a
    small image, or shrunk to :data:`_TILE` pixels on its long side."""
    tiles = []
    for im in sorted((i for i in rec.images.values() if i.has_pose), key=lambda i: i.name)[:count]:
        bgr = cv2.imread(str(image_dir / im.name), cv2.IMREAD_COLOR)
        if bgr is None:
            continue
        obs = [p for p in im.points2D if p.has_point3D()]
        xy = np.array([p.xy for p in obs]).reshape(-1, 2)  # COLMAP's pixels: scaling them needs no offset
        proj = [im.project_point(rec.points3D[p.point3D_id].xyz) for p in obs]
        rep = np.array([q for q in proj if q is not None]).reshape(-1, 2)
        shrink = min(1.0, _TILE / max(bgr.shape[:2]))
        scale = 2 if 2 * max(bgr.shape[:2]) <= _TILE else 1
        mask = masks.get(im.name)
        if shrink < 1.0:
            size = (round(bgr.shape[1] * shrink), round(bgr.shape[0] * shrink))
            bgr = cv2.resize(bgr, size, interpolation=cv2.INTER_AREA)
            mask = None if mask is None else cv2.resize(mask.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST)
            xy, rep = xy * shrink, rep * shrink
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB).astype(np.float32) / 255
        tile = draw_keypoints(rgb, xy - COLMAP_PIXEL_OFFSET, mask, colour=(255, 255, 0), scale=scale)
        _dots(tile, rep - COLMAP_PIXEL_OFFSET, scale=scale)
        tiles.append(tile)
    if tiles:
        grid = overlay_grid([tiles[i : i + 2] for i in range(0, len(tiles), 2)])
        cv2.imwrite(str(path), cv2.cvtColor(grid, cv2.COLOR_RGB2BGR))


def _dots(tile: np.ndarray, xy: np.ndarray, scale: int) -> None:
    """Small cyan dots at ``xy`` (semavoid's pixels) on an upscaled tile, in place."""
    for x, y in xy:
        cv2.circle(tile, (int(round((x + 0.5) * scale)), int(round((y + 0.5) * scale))), 1, (0, 255, 255), -1)
