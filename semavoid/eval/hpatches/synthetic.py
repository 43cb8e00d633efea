"""Write an HPatches-layout folder from your own photos: a quick, download-free check of a feature method.

``i_*`` sequences change the illumination (identity homographies), ``v_*`` sequences warp the photo by random
perspective homographies written to ``H_1_k``; ``semavoid-eval +benchmark=hpatches benchmark.sequences=null
benchmark.root=DIR`` evaluates the folder.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import cv2
import numpy as np

from ...errors import ConfigError

__all__ = ["random_homography", "write_homography_sequences"]


def random_homography(rng: np.random.Generator, width: int, height: int, strength: float = 0.08) -> np.ndarray:
    """``(3,3)`` perspective warp moving each image corner by up to ``strength`` of the image size."""
    src = np.array([[0, 0], [width - 1, 0], [0, height - 1], [width - 1, height - 1]], np.float32)
    jitter = rng.uniform(-strength, strength, (4, 2)).astype(np.float32) * np.array([width, height], np.float32)
    return cv2.getPerspectiveTransform(src, src + jitter).astype(np.float64)


def write_homography_sequences(
    root: str | Path,
    photos: Mapping[str, np.ndarray],
    *,
    seed: int = 0,
    size: tuple[int, int] | None = (320, 240),
    strength: float = 0.08,
) -> list[str]:
    """Write ``root/<name>/1.ppm..6.ppm`` and ``H_1_2..H_1_6`` for every photo.

    Args:
        root: output folder.
        photos: sequence name (``i_...`` or ``v_...``) -> ``(H,W,3)`` uint8 RGB photo.
        seed: of the homographies and illumination changes.
        size: ``(width, height)`` the photos are resized to (None keeps them).
        strength: corner displacement of the ``v_`` homographies, as a fraction of the image size.

    Returns:
        the sequence names.
    """
    rng = np.random.default_rng(seed)
    root = Path(root)
    for name, photo in photos.items():
        if not name.startswith(("i_", "v_")):
            raise ConfigError(f"sequence names start with i_ (illumination) or v_ (viewpoint), got {name!r}")
        base = cv2.resize(photo, size, interpolation=cv2.INTER_AREA) if size else photo
        seq = root / name
        seq.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(seq / "1.ppm"), cv2.cvtColor(base, cv2.COLOR_RGB2BGR))
        h, w = base.shape[:2]
        for k in range(2, 7):
            if name.startswith("i_"):
                H = np.eye(3)
                gamma, gain = rng.uniform(0.6, 1.3), rng.uniform(0.8, 1.1)
                img = np.clip(255 * (base / 255.0) ** gamma * gain, 0, 255).astype(np.uint8)
            else:
                H = random_homography(rng, w, h, strength)
                img = cv2.warpPerspective(base, H, (w, h), flags=cv2.INTER_LINEAR)
            cv2.imwrite(str(seq / f"{k}.ppm"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
            np.savetxt(seq / f"H_1_{k}", H)
    return list(photos)
