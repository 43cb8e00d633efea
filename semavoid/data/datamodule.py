"""The LightningDataModule shared by every dataset, and the builders Hydra configs point at."""

from __future__ import annotations

from collections.abc import Sequence

import lightning as L
import torch
import torch.distributed as dist
from lightning.pytorch.overrides.distributed import UnrepeatedDistributedSampler
from torch.utils.data import DataLoader, Dataset

from ..errors import ConfigError
from ..masks.synthetic import SyntheticMaskSource
from .datasets import SyntheticScenes
from .synthetic import CLASSES, SceneConfig

__all__ = ["SemanticDataModule", "synthetic_datamodule"]


class SemanticDataModule(L.LightningDataModule):
    """Train/val/test loaders over datasets that yield ``{"image", "mask", "name"}``.

    Batches are ``{"image": (B,3,H,W) float, "mask": (B,H,W) bool, "name": list[str]}``. Training batches are
    shuffled with a seeded generator and drop the last incomplete batch; validation and test keep their order, so
    the ``limit_val_batches`` validation batches are the same at every validation.

    Args:
        train, val, test: the datasets (``test`` may be None: the held-out summary then uses ``val``).
        batch_size: images per batch (all splits).
        num_workers: loader processes.
        seed: seed of the training shuffle.
        avoid: the avoided class names (recorded for summaries).
    """

    def __init__(
        self,
        train: Dataset,
        val: Dataset,
        test: Dataset | None,
        batch_size: int,
        num_workers: int = 0,
        seed: int = 0,
        avoid: Sequence[str] = (),
    ):
        super().__init__()
        if batch_size < 1:
            raise ConfigError(f"data.batch_size must be >= 1, got {batch_size}")
        self.train_set, self.val_set, self.test_set = train, val, test
        self.batch_size, self.num_workers, self.seed = int(batch_size), int(num_workers), int(seed)
        self.avoid = tuple(avoid)

    def _loader(self, ds: Dataset, shuffle: bool, distributed: bool = True) -> DataLoader:
        gen = torch.Generator().manual_seed(self.seed) if shuffle else None
        sampler = None
        if distributed and not shuffle and dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1:
            # Lightning's default DistributedSampler pads evaluation splits with repeated images, which would bias
            # the validation KL and avoidance means; each image is evaluated by exactly one process here.
            sampler = UnrepeatedDistributedSampler(ds, shuffle=False)
        return DataLoader(
            ds,
            batch_size=self.batch_size,
            shuffle=shuffle,
            sampler=sampler,
            drop_last=shuffle,
            generator=gen,
            num_workers=self.num_workers,
            persistent_workers=self.num_workers > 0,
        )

    def train_dataloader(self) -> DataLoader:
        return self._loader(self.train_set, shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader(self.val_set, shuffle=False)

    def test_dataloader(self) -> DataLoader:
        return self._loader(self.test_set if self.test_set is not None else self.val_set, shuffle=False)

    def summary_dataloader(self) -> DataLoader:
        """The whole test split in one process (the held-out summary runs on rank 0 after a DDP fit)."""
        return self._loader(self.test_set if self.test_set is not None else self.val_set, False, distributed=False)


def synthetic_datamodule(
    avoid: Sequence[str] = ("person",),
    dilate: int = 0,
    size: int = 128,
    num_train: int = 4000,
    num_val: int = 128,
    num_test: int = 128,
    seed: int = 0,
    batch_size: int = 8,
    num_workers: int = 0,
    clutter: int = 10,
    objects: Sequence[int] = (2, 4),
    scale: Sequence[float] = (0.3, 0.55),
    classes: Sequence[str] = CLASSES,
) -> SemanticDataModule:
    """The embedded synthetic dataset (no download): scenes with ``person`` and ``car`` objects.

    Args:
        avoid: classes whose pixels are masked (``[]`` = plain distillation).
        dilate: mask margin in pixels.
        size: square image side (pixels).
        num_train, num_val, num_test: split sizes.
        seed: generator seed (splits are disjoint by construction).
        batch_size, num_workers: loader settings.
        clutter, objects, scale, classes: see :class:`~semavoid.data.synthetic.SceneConfig`.
    """
    masks = SyntheticMaskSource(list(avoid), dilate=dilate)
    scene = SceneConfig(
        height=size,
        width=size,
        clutter=clutter,
        objects=(int(objects[0]), int(objects[1])),
        classes=tuple(classes),
        scale=(float(scale[0]), float(scale[1])),
    )
    sets = {
        s: SyntheticScenes(s, n, seed, masks, scene)
        for s, n in (("train", num_train), ("val", num_val), ("test", num_test))
    }
    return SemanticDataModule(sets["train"], sets["val"], sets["test"], batch_size, num_workers, seed, masks.avoid)
