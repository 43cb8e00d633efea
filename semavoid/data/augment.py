"""Batch augmentation on the device with kornia: flips (image and mask alike) and photometric jitter (image)."""

from __future__ import annotations

import kornia.augmentation as K
import torch
from torch import Tensor, nn

from ..config.sections import AugmentConfig

__all__ = ["BatchAugment"]

_DEFAULTS = AugmentConfig()


class BatchAugment(nn.Module):
    """Augments a training batch ``{"image": (B,3,H,W), "mask": (B,H,W) bool, ...}`` in place of the loader.

    Teacher and student both see the augmented image, so the target moves with it; flips are applied to the mask
    too. The arguments and their defaults are :class:`~semavoid.config.AugmentConfig`'s (the ``augment`` section):
    all probabilities 0 (no augmentation, as in the paper).

    Args:
        hflip: probability of a horizontal flip per image.
        vflip: probability of a vertical flip per image.
        jitter: probability of colour jitter per image.
        brightness, contrast, saturation, hue: kornia ``ColorJitter`` ranges.

    Raises:
        ConfigError: a probability outside [0, 1].
    """

    def __init__(
        self,
        hflip: float = _DEFAULTS.hflip,
        vflip: float = _DEFAULTS.vflip,
        jitter: float = _DEFAULTS.jitter,
        brightness: float = _DEFAULTS.brightness,
        contrast: float = _DEFAULTS.contrast,
        saturation: float = _DEFAULTS.saturation,
        hue: float = _DEFAULTS.hue,
    ):
        super().__init__()
        AugmentConfig(  # its checks: the same for the config section and for Python callers
            hflip=hflip, vflip=vflip, jitter=jitter, brightness=brightness, contrast=contrast, saturation=saturation,
            hue=hue,
        )  # fmt: skip
        self.hflip, self.vflip = float(hflip), float(vflip)
        self.colour = K.ColorJitter(brightness, contrast, saturation, hue, p=jitter) if jitter > 0 else None

    @property
    def active(self) -> bool:
        """Whether any augmentation can happen."""
        return self.hflip > 0 or self.vflip > 0 or self.colour is not None

    def _flip(self, image: Tensor, mask: Tensor, p: float, dim: int) -> tuple[Tensor, Tensor]:
        if p <= 0:
            return image, mask
        pick = torch.rand(image.shape[0], device=image.device) < p
        image = torch.where(pick[:, None, None, None], image.flip(dim), image)
        mask = torch.where(pick[:, None, None], mask.flip(dim - 1), mask)
        return image, mask

    def forward(self, batch: dict) -> dict:
        """A new batch dict with augmented ``image`` and ``mask``."""
        image, mask = batch["image"], batch["mask"]
        image, mask = self._flip(image, mask, self.hflip, dim=3)
        image, mask = self._flip(image, mask, self.vflip, dim=2)
        if self.colour is not None:
            image = self.colour(image).clamp(0, 1)
        return {**batch, "image": image, "mask": mask}
