"""Mask sources: where the masks of the classes to avoid come from."""

from .base import MaskSource, dilate_mask
from .folder import FolderMaskSource
from .synthetic import SyntheticMaskSource

__all__ = ["MaskSource", "FolderMaskSource", "SyntheticMaskSource", "dilate_mask"]
