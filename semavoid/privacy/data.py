"""The attacker's training images and the audited images, which never overlap."""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..data.synthetic import SceneConfig, render_scene
from ..errors import DataError
from ..eval.images import file_source, load_rgb
from ..masks.folder import FolderMaskSource
from ..masks.synthetic import SyntheticMaskSource

__all__ = ["synthetic_split", "folder_split", "square", "square_box", "check_disjoint"]


def _square_geometry(h: int, w: int, size: int) -> tuple[float, int, int, int, int]:
    s = size / min(h, w)
    nh, nw = max(size, round(h * s)), max(size, round(w * s))
    return s, nh, nw, (nh - size) // 2, (nw - size) // 2


def square(image: np.ndarray, size: int, mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Resize the shorter side to ``size`` and center-crop ``size x size`` (mask by nearest neighbour)."""
    h, w = image.shape[:2]
    s, nh, nw, y0, x0 = _square_geometry(h, w, size)
    image = cv2.resize(image, (nw, nh), interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR)
    image = image[y0 : y0 + size, x0 : x0 + size]
    if mask is not None:
        mask = cv2.resize(mask.astype(np.uint8), (nw, nh), interpolation=cv2.INTER_NEAREST_EXACT).astype(bool)
        mask = mask[y0 : y0 + size, x0 : x0 + size]
    return image, mask


def square_box(box: Sequence[float], h: int, w: int, size: int) -> tuple[tuple[float, ...], float]:
    """An ``x0,y0,x1,y1`` box of an ``(h,w)`` image in :func:`square`'s output, clipped; and the fraction of its
    area that survives the crop (0 when it is cut away)."""
    s, nh, nw, y0, x0 = _square_geometry(h, w, size)
    sx, sy = nw / w, nh / h  # exact per-axis factors of the rounded resize
    b = np.array([box[0] * sx - x0, box[1] * sy - y0, box[2] * sx - x0, box[3] * sy - y0])
    area = max(0.0, b[2] - b[0]) * max(0.0, b[3] - b[1])
    c = np.clip(b, 0, size)
    kept = max(0.0, c[2] - c[0]) * max(0.0, c[3] - c[1])
    return tuple(float(v) for v in c), (float(kept / area) if area > 0 else 0.0)


def synthetic_split(split: str, n: int, seed: int, size: int, classes: Sequence[str]) -> list[dict[str, Any]]:
    """Records ``{name, source, load, mask}`` of the demo's scenes (attack on ``train``, audit on ``test``)."""
    from ..data.datasets import SPLITS

    masks, scene = SyntheticMaskSource(list(classes)), SceneConfig(height=size, width=size)
    out = []
    for i in range(n):
        key = (seed, SPLITS[split], i)
        image, labels = render_scene(key, scene)
        u8 = np.round(image * 255).astype(np.uint8)
        out.append({
            "name": f"{split}/{i:06d}.png", "source": f"synthetic:{key}:{scene}", "image": u8,
            "mask": masks({"labels": labels, "height": size, "width": size}),
        })  # fmt: skip
    return out


def folder_split(
    images: str, size: int, masks: str | None = None, classes: Mapping[str, int] | None = None, avoid=()
) -> list[dict[str, Any]]:
    """Records of an image folder, squared to ``size``; with ``masks`` (label PNGs) their class masks."""
    root = Path(images)
    paths = sorted(p for p in root.iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png", ".ppm", ".bmp"))
    if not paths:
        raise DataError(f"no images in {root}")
    source = FolderMaskSource(masks, classes or {}, list(avoid)) if masks else None
    out = []
    for p in paths:
        image = load_rgb(p)
        mask = source({"name": p.name, "height": image.shape[0], "width": image.shape[1]}) if source else None
        image, mask = square(image, size, mask)
        out.append({"name": f"{root.name}/{p.name}", "source": file_source(p), "image": image, "path": p,
                    "mask": mask if mask is not None else np.zeros(image.shape[:2], bool)})  # fmt: skip
    return out


def check_disjoint(attack: Sequence[dict], audit: Sequence[dict]) -> None:
    """The attacker must never train on an audited image (same file content): DataError otherwise."""
    digest = lambda r: hashlib.sha1(Path(r["path"]).read_bytes()).hexdigest() if "path" in r else r["source"]  # noqa: E731
    shared = {digest(r) for r in attack} & {digest(r) for r in audit}
    if shared:
        raise DataError(f"{len(shared)} image(s) are both in the attacker's training set and in the audited set")
