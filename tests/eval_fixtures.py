"""Small benchmark folders written by the tests from real photos in scikit-image's wheel."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from skimage import data as skdata

from semavoid.eval.avoidance_data import voc_colormap
from semavoid.eval.make_hpatches import write_homography_sequences


def write_hpatches(root: Path, seed: int = 0, size: tuple[int, int] = (320, 240)) -> list[str]:
    """Two sequences in HPatches' layout: ``i_coffee`` (illumination) and ``v_astronaut`` (random homographies)."""
    return write_homography_sequences(
        root, {"i_coffee": skdata.coffee(), "v_astronaut": skdata.astronaut()}, seed=seed, size=size
    )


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
