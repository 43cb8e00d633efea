"""Images with class masks for the ``avoidance`` benchmark: Pascal VOC, COCO, or the demo's synthetic scenes.

Each reader yields records ``{"name", "path"|"render", "mask"}`` of the images whose class fraction is at least
``min_fraction`` (the paper keeps 888 VOC2012 ``person`` images with 1%).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ...data.synthetic import SceneConfig, render_scene
from ...errors import ConfigError, DataError, MissingResourceError
from ...masks.coco import CocoMaskSource
from ...masks.synthetic import SyntheticMaskSource

__all__ = ["VOC_CLASSES", "voc_colormap", "read_voc_labels", "voc_records", "coco_records", "synthetic_records"]

VOC_CLASSES = (
    "background", "aeroplane", "bicycle", "bird", "boat", "bottle", "bus", "car", "cat", "chair", "cow",
    "diningtable", "dog", "horse", "motorbike", "person", "pottedplant", "sheep", "sofa", "train", "tvmonitor",
)  # fmt: skip
VOC_VOID = 255


def voc_colormap(n: int = 256) -> np.ndarray:
    """``(n,3)`` uint8 RGB palette of VOC's indexed PNGs (class i's colour from the bits of i)."""
    cmap = np.zeros((n, 3), np.uint8)
    for i in range(n):
        c, r, g, b = i, 0, 0, 0
        for j in range(8):
            r |= ((c >> 0) & 1) << (7 - j)
            g |= ((c >> 1) & 1) << (7 - j)
            b |= ((c >> 2) & 1) << (7 - j)
            c >>= 3
        cmap[i] = (r, g, b)
    return cmap


_PALETTE_LOOKUP = {tuple(int(v) for v in rgb): i for i, rgb in enumerate(voc_colormap())}


def read_voc_labels(path: Path) -> np.ndarray:
    """VOC class indices ``(H,W)`` uint8 of a ``SegmentationClass`` PNG (indexed or already single-channel).

    OpenCV expands indexed PNGs to colour, so colours are mapped back through the VOC palette; an unknown colour
    is an error rather than a silent background.
    """
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DataError(f"cannot read the VOC label image {path}")
    if img.ndim == 2:
        return img.astype(np.uint8)
    rgb = cv2.cvtColor(img[..., :3], cv2.COLOR_BGR2RGB).reshape(-1, 3)
    colours, inverse = np.unique(rgb, axis=0, return_inverse=True)
    ids = np.array([_PALETTE_LOOKUP.get(tuple(int(v) for v in c), -1) for c in colours])
    if (ids < 0).any():
        raise DataError(f"{path} has colours outside the VOC palette, e.g. {colours[ids < 0][0].tolist()}")
    return ids[inverse.ravel()].astype(np.uint8).reshape(img.shape[:2])


def _class_ids(classes: Sequence[str]) -> list[int]:
    unknown = [c for c in classes if c not in VOC_CLASSES]
    if unknown:
        raise ConfigError(f"unknown VOC class(es) {unknown}; valid: {list(VOC_CLASSES)}")
    return [VOC_CLASSES.index(c) for c in classes]


def voc_records(root: str, classes: Sequence[str], min_fraction: float) -> tuple[list[dict[str, Any]], int]:
    """VOC-style ``root/JPEGImages/<stem>.jpg`` + ``root/SegmentationClass/<stem>.png`` (every labelled image).

    Returns:
        the kept records (``mask`` is bool ``(H,W)``) and the number of labelled images seen.
    """
    rootp = Path(root)
    labels_dir, images_dir = rootp / "SegmentationClass", rootp / "JPEGImages"
    if not labels_dir.is_dir() or not images_dir.is_dir():
        raise MissingResourceError(
            f"no VOC layout at benchmark.root={root!r} (needs JPEGImages/ and SegmentationClass/). Download "
            "VOCtrainval_11-May-2012.tar from http://host.robots.ox.ac.uk/pascal/VOC/voc2012/ and pass "
            "benchmark.root=<...>/VOCdevkit/VOC2012"
        )
    ids = _class_ids(classes)
    records, seen = [], 0
    for label_path in sorted(labels_dir.glob("*.png")):
        seen += 1
        mask = np.isin(read_voc_labels(label_path), ids)
        if mask.mean() >= min_fraction:
            image = images_dir / f"{label_path.stem}.jpg"
            records.append({"name": image.name, "path": image, "mask": mask})
    return records, seen


def coco_records(
    root: str, annotations: str, classes: Sequence[str], min_fraction: float
) -> tuple[list[dict[str, Any]], int]:
    """COCO images under ``root`` with masks from the instances json ``annotations`` (polygons and RLE)."""
    if not Path(root).is_dir():
        raise MissingResourceError(f"COCO image folder not found: benchmark.root={root!r} (e.g. <coco>/val2017)")
    source = CocoMaskSource(annotations, avoid=list(classes))
    all_records = source.records()
    records = []
    for r in all_records:
        if source.class_fraction(r["image_id"]) >= min_fraction:
            records.append({"name": r["name"], "path": Path(root) / r["name"], "mask": source(r)})
    return records, len(all_records)


def synthetic_records(
    classes: Sequence[str], min_fraction: float, num_images: int, seed: int, size: int
) -> tuple[list[dict[str, Any]], int]:
    """The demo's held-out ``test`` scenes (the same images as the training summary for the same seed)."""
    from ...data.datasets import SPLITS

    masks = SyntheticMaskSource(list(classes))
    scene = SceneConfig(height=size, width=size)
    records = []
    for i in range(num_images):
        seed_i = (seed, SPLITS["test"], i)
        _, labels = render_scene(seed_i, scene)
        mask = masks({"labels": labels, "height": size, "width": size})
        if mask.mean() >= min_fraction:
            records.append(
                {
                    "name": f"test_{i:06d}.png",
                    "render": _renderer(seed_i, scene),
                    "mask": mask,
                    "source": f"synthetic:{seed_i}:{scene}",
                }
            )
    return records, num_images


def _renderer(seed: tuple[int, ...], scene: SceneConfig) -> Callable[[], np.ndarray]:
    def render() -> np.ndarray:
        image, _ = render_scene(seed, scene)
        return np.round(image * 255).astype(np.uint8)

    return render
