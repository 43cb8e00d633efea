"""Masks of the synthetic scenes, read from their exact label maps."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..data.synthetic import CLASSES
from .base import MaskSource

__all__ = ["SyntheticMaskSource"]


class SyntheticMaskSource(MaskSource):
    """Masks from ``record["labels"]`` (uint8 ``(H,W)``, 0 = background, i = ``CLASSES[i-1]``)."""

    @property
    def class_names(self) -> tuple[str, ...]:
        return CLASSES

    def class_mask(self, record: Mapping[str, Any]) -> np.ndarray:
        ids = [CLASSES.index(a) + 1 for a in self.avoid]
        return np.isin(record["labels"], ids)
