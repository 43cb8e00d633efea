"""Datasets yield ``{"image": float (3,H,W) in [0,1], "mask": bool (H,W), "name": str}``."""

from __future__ import annotations

import torch
from torch.utils.data import Dataset

from ..masks.base import MaskSource
from .synthetic import SceneConfig, render_scene

__all__ = ["SyntheticScenes", "SPLITS"]

SPLITS = {"train": 0, "val": 1, "test": 2}


class SyntheticScenes(Dataset):
    """Scenes rendered on the fly from ``(seed, split, index)``: the same index always gives the same image, and the
    splits never share an image.

    Args:
        split: ``train``, ``val`` or ``test``.
        num_images: length of the split.
        seed: base seed of the generator.
        mask_source: turns the scene's label map into the avoided-class mask.
        scene: scene parameters.
    """

    def __init__(self, split: str, num_images: int, seed: int, mask_source: MaskSource, scene: SceneConfig):
        if split not in SPLITS:
            raise ValueError(f"split must be one of {list(SPLITS)}, got {split!r}")
        if num_images < 1:
            raise ValueError(f"num_images must be >= 1, got {num_images}")
        self.split, self.num_images, self.seed = split, int(num_images), int(seed)
        self.mask_source, self.scene = mask_source, scene

    def __len__(self) -> int:
        return self.num_images

    def __getitem__(self, index: int) -> dict:
        if not 0 <= index < self.num_images:
            raise IndexError(index)
        image, labels = render_scene((self.seed, SPLITS[self.split], int(index)), self.scene)
        name = f"{self.split}_{index:06d}"
        record = {"name": name, "height": image.shape[0], "width": image.shape[1], "labels": labels}
        return {
            "image": torch.from_numpy(image).permute(2, 0, 1).contiguous(),
            "mask": torch.from_numpy(self.mask_source(record)),
            "name": name,
        }
