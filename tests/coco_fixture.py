"""A tiny COCO-format dataset written by the tests: every segmentation kind, a crowd, junk image files."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
from pycocotools import mask as mask_utils

CATEGORIES = [(1, "person"), (3, "car"), (6, "bus"), (18, "dog")]
# file name -> (height, width); corrupt.jpg is random bytes and empty.jpg has zero bytes
IMAGES = {
    "a.jpg": (30, 40),
    "b.png": (48, 36),
    "c.jpg": (40, 40),
    "d.png": (32, 48),
    "e.jpg": (50, 50),
    "f.jpg": (36, 30),
    "corrupt.jpg": (30, 30),
    "empty.jpg": (30, 30),
}
KEPT_PERSON = ["a.jpg", "b.png", "c.jpg", "d.png", "corrupt.jpg", "empty.jpg"]  # e.jpg: 4 px of 2500 are person


def box(h: int, w: int, y0: int, y1: int, x0: int, x1: int) -> np.ndarray:
    m = np.zeros((h, w), np.uint8)
    m[y0:y1, x0:x1] = 1
    return m


def uncompressed_rle(m: np.ndarray) -> dict:
    """COCO's uncompressed RLE: run lengths of the column-major pixels, starting with a run of zeros."""
    flat = m.flatten(order="F")
    change = np.flatnonzero(np.diff(flat)) + 1
    bounds = np.concatenate([[0], change, [flat.size]])
    counts = np.diff(bounds).tolist()
    return {"size": list(m.shape), "counts": [0, *counts] if flat[0] else counts}


def compressed_rle(m: np.ndarray) -> dict:
    rle = mask_utils.encode(np.asfortranarray(m))
    return {"size": rle["size"], "counts": rle["counts"].decode("ascii")}


def write_tiny_coco(tmp_path: Path) -> tuple[Path, Path]:
    """A tiny COCO: images of several sizes and formats, every segmentation kind, a crowd, junk image files."""
    images = tmp_path / "images"
    images.mkdir()
    rng = np.random.default_rng(0)
    for name, (h, w) in IMAGES.items():
        if name == "d.png":  # 16-bit RGBA
            cv2.imwrite(str(images / name), rng.integers(0, 65536, (h, w, 4), dtype=np.uint16))
        elif name == "b.png":  # grayscale
            cv2.imwrite(str(images / name), rng.integers(0, 256, (h, w), dtype=np.uint8))
        elif name == "corrupt.jpg":
            (images / name).write_bytes(rng.integers(0, 256, 300, dtype=np.uint8).tobytes())
        elif name == "empty.jpg":
            (images / name).write_bytes(b"")
        else:
            cv2.imwrite(str(images / name), rng.integers(0, 256, (h, w, 3), dtype=np.uint8))
    ids = {name: i + 1 for i, name in enumerate(IMAGES)}
    segs = [  # (image, category id, segmentation, iscrowd)
        ("a.jpg", 1, [[5.0, 3.0, 25.0, 4.0, 22.0, 26.0, 6.0, 20.0]], 0),
        ("a.jpg", 1, [[20.0, 10.0, 30.0, 10.0, 30.0, 20.0], [32.0, 2.0, 38.0, 2.0, 38.0, 8.0]], 0),
        ("a.jpg", 18, [[30.0, 18.0, 39.0, 18.0, 39.0, 29.0, 30.0, 29.0]], 0),  # a dog, never a person
        ("b.png", 1, uncompressed_rle(box(48, 36, 5, 30, 4, 20)), 0),
        ("b.png", 3, [[20.0, 30.0, 35.0, 30.0, 35.0, 47.0, 20.0, 47.0]], 0),
        ("c.jpg", 1, compressed_rle(box(40, 40, 10, 35, 2, 12)), 0),
        ("c.jpg", 6, [[15.0, 5.0, 39.0, 5.0, 39.0, 30.0]], 0),
        ("d.png", 1, compressed_rle(box(32, 48, 0, 16, 20, 48)), 1),  # a crowd of people
        ("e.jpg", 1, uncompressed_rle(box(50, 50, 10, 12, 10, 12)), 0),  # 0.16% person
        ("f.jpg", 18, [[2.0, 2.0, 20.0, 2.0, 20.0, 30.0]], 0),
        ("f.jpg", 3, [[1.0, 1.0, 28.0, 1.0, 28.0, 34.0, 1.0, 34.0]], 0),
        ("corrupt.jpg", 1, [[0.0, 0.0, 29.0, 0.0, 29.0, 29.0]], 0),
        ("empty.jpg", 1, [[0.0, 0.0, 29.0, 0.0, 29.0, 29.0]], 0),
    ]
    data = {
        "images": [{"id": ids[n], "file_name": n, "height": h, "width": w} for n, (h, w) in IMAGES.items()],
        "annotations": [
            {"id": i + 1, "image_id": ids[n], "category_id": c, "segmentation": s, "iscrowd": crowd, "area": 1.0}
            for i, (n, c, s, crowd) in enumerate(segs)
        ],
        "categories": [{"id": i, "name": n, "supercategory": n} for i, n in CATEGORIES],
    }
    ann = tmp_path / "annotations" / "instances_tiny.json"
    ann.parent.mkdir()
    ann.write_text(json.dumps(data))
    return images, ann
