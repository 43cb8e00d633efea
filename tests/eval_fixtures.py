"""Small benchmark folders written by the tests from real photos in scikit-image's wheel."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from skimage import data as skdata

from semavoid.eval.avoidance.data import voc_colormap
from semavoid.eval.hpatches.synthetic import write_homography_sequences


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


# three identities, each a distinct outfit (top colour, bottom colour), RGB
OUTFITS = {1: ((220, 30, 30), (30, 30, 200)), 2: ((30, 200, 40), (240, 240, 240)), 3: ((250, 200, 0), (90, 40, 10))}


def write_prw(root: Path, seed: int = 0) -> dict[str, int]:
    """A PRW-layout folder: 6 frames (160x240) from two cameras, each showing the three identities of ``OUTFITS``
    (and one person of unknown identity, id -2) on a textured background; queries are camera 1's persons."""
    from scipy.io import savemat

    rng = np.random.default_rng(seed)
    (root / "frames").mkdir(parents=True)
    (root / "annotations").mkdir()
    names, queries = [], []
    for cam in (1, 2):
        for t in range(1, 4):
            name = f"c{cam}s1_{t:06d}"
            bg = cv2.resize(skdata.brick(), (240, 160))
            img = np.stack([bg] * 3, -1).astype(np.uint8)
            rows = []
            xs = rng.permutation([52, 90, 128, 166])
            for pid, x in zip([1, 2, 3, -2], xs):
                y, w, h = int(rng.integers(40, 70)), 22, 70
                top, bottom = OUTFITS.get(pid, ((128, 128, 128), (128, 128, 128)))
                img[y : y + h // 2, x : x + w] = top
                img[y + h // 2 : y + h, x : x + w] = bottom
                rows.append([pid, x, y, w, h])
                if cam == 1 and pid > 0 and t <= 2:
                    queries.append(f"{pid} {x} {y} {w} {h} {name}")
            cv2.imwrite(str(root / "frames" / f"{name}.jpg"), img[..., ::-1])
            savemat(str(root / "annotations" / f"{name}.jpg.mat"), {"box_new": np.array(rows, np.float64)})
            names.append(name)
    savemat(str(root / "frame_test.mat"), {"img_index_test": np.array(names, dtype=object).reshape(-1, 1)})
    (root / "query_info.txt").write_text("\n".join(queries) + "\n")
    return {"frames": len(names), "queries": len(queries), "gallery": 3 * len(names)}
