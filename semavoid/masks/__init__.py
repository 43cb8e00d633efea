"""Mask sources: where the masks of the classes to avoid come from."""

from .background import BackgroundMaskSource
from .base import MASK_SOURCES, MaskSource, build_mask_source, dilate_mask, register_mask_source
from .coco import CocoMaskSource
from .folder import FolderMaskSource
from .segnet import LiteSegNet, SegNetMaskSource
from .synthetic import SyntheticMaskSource

__all__ = [
    "MASK_SOURCES",
    "MaskSource",
    "build_mask_source",
    "register_mask_source",
    "FolderMaskSource",
    "BackgroundMaskSource",
    "CocoMaskSource",
    "SyntheticMaskSource",
    "SegNetMaskSource",
    "LiteSegNet",
    "dilate_mask",
]
