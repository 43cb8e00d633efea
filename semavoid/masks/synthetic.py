"""Masks of the synthetic scenes, read from their exact label maps."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .base import MaskSource, register_mask_source

__all__ = ["SyntheticMaskSource", "SYNTHETIC_CLASSES"]

# The classes the demo scene renderer (semavoid.data.synthetic) draws; label i in a scene is SYNTHETIC_CLASSES[i-1].
SYNTHETIC_CLASSES: tuple[str, ...] = ("person", "car")


@register_mask_source("synthetic")
class SyntheticMaskSource(MaskSource):
    """Masks from ``record["labels"]`` (uint8 ``(H,W)``, 0 = background, i = ``SYNTHETIC_CLASSES[i-1]``)."""

    @property
    def class_names(self) -> tuple[str, ...]:
        return SYNTHETIC_CLASSES

    def identity_extra(self) -> dict[str, Any]:
        """The label of each avoided class."""
        return {"classes": {a: SYNTHETIC_CLASSES.index(a) + 1 for a in self.avoid}}

    def class_mask(self, record: Mapping[str, Any]) -> np.ndarray:
        ids = [SYNTHETIC_CLASSES.index(a) + 1 for a in self.avoid]
        return np.isin(record["labels"], ids)
