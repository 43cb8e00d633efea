"""Small benchmark folders written by the tests from real photos in scikit-image's wheel."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from skimage import data as skdata

from semavoid.eval.avoidance_data import voc_colormap


def random_homography(rng: np.random.Generator, w: int, h: int, strength: float = 0.08) -> np.ndarray:
    """A mild random perspective warp: the image corners moved by up to ``strength`` of the image size."""
    src = np.array([[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1]], np.float32)
    dst = src + rng.uniform(-strength, strength, (4, 2)).astype(np.float32) * np.array([w, h], np.float32)
    return cv2.getPerspectiveTransform(src, dst).astype(np.float64)


def write_hpatches(root: Path, seed: int = 0, size: tuple[int, int] = (320, 240)) -> list[str]:
    """Two sequences in HPatches' layout: ``i_coffee`` (illumination changes, identity H) and ``v_astronaut``
    (random homographies). Returns the sequence names."""
    rng = np.random.default_rng(seed)
    photos = {"i_coffee": skdata.coffee(), "v_astronaut": skdata.astronaut()}
    for seq, photo in photos.items():
        base = cv2.resize(photo, size, interpolation=cv2.INTER_AREA)
        (root / seq).mkdir(parents=True)
        cv2.imwrite(str(root / seq / "1.ppm"), cv2.cvtColor(base, cv2.COLOR_RGB2BGR))
        h, w = base.shape[:2]
        for k in range(2, 7):
            if seq.startswith("i_"):
                H = np.eye(3)
                gain = rng.uniform(0.6, 1.3)
                img = np.clip(255 * (base / 255.0) ** gain * rng.uniform(0.8, 1.1), 0, 255).astype(np.uint8)
            else:
                H = random_homography(rng, w, h)
                img = cv2.warpPerspective(base, H, (w, h), flags=cv2.INTER_LINEAR)
            cv2.imwrite(str(root / seq / f"{k}.ppm"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
            np.savetxt(root / seq / f"H_1_{k}", H)
    return list(photos)


def write_voc(root: Path) -> dict[str, float]:
    """A VOC-style folder: colour label PNGs (what OpenCV makes of VOC's palette PNGs) with person (15), void (255)
    and dog (12) pixels. Returns the person fraction per image stem."""
    cmap = voc_colormap()
    (root / "JPEGImages").mkdir(parents=True)
    (root / "SegmentationClass").mkdir()
    fractions = {}
    for i, person_rows in enumerate([0, 2, 20]):  # 0 %, 0.5 %, 5 % of a 40x100 image
        labels = np.zeros((40, 100), np.uint8)
        labels[:person_rows, :10] = 15
        labels[30:32, :] = 255
        labels[35:, 50:] = 12
        stem = f"2007_{i:06d}"
        cv2.imwrite(str(root / "SegmentationClass" / f"{stem}.png"), cv2.cvtColor(cmap[labels], cv2.COLOR_RGB2BGR))
        img = (skdata.camera()[:40, :100, None] * np.ones(3, np.uint8)).astype(np.uint8)
        cv2.imwrite(str(root / "JPEGImages" / f"{stem}.jpg"), img)
        fractions[stem] = float((labels == 15).mean())
    return fractions
