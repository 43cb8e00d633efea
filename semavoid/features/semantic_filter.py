"""The ``+SN`` baseline: any feature method with keypoints kept off a class mask at inference.

This is composition, not a new method: :class:`SemanticFilter` asks a *masker* for the pixels to avoid, then either

- ``mode="filter"`` (the paper's DeDoDe+SN, the default): the method detects on the whole image and the keypoints on
  the mask are dropped, so fewer than ``max_keypoints`` remain when its top-k touch the mask;
- ``mode="refill"``: the mask is passed as ``exclude`` to the method, which fills its budget from the other pixels.

Maskers:

- ``"gt"`` (:class:`GroundTruthMasker`): the benchmark's own class mask, an *oracle* segmentation network (only
  benchmarks that have masks);
- any :class:`~semavoid.masks.MaskSource`, e.g. :class:`~semavoid.masks.SegNetMaskSource` running YOLOv8-seg on each
  image (the paper's +SN) or a folder of masks predicted offline, called with the benchmark record
  ``{"name", "height", "width", "image", ...}``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ..errors import ConfigError, DataError
from ..identity import Identified
from ..masks.base import MaskSource, dilate_mask, on_mask
from .base import FeatureMethod, Features

__all__ = ["SemanticFilter", "GroundTruthMasker", "Extractor", "PlainExtractor", "MODES", "ORACLE_TAG"]

MODES = ("filter", "refill")
# what a +SN method's label ends with when its masks are the benchmark's own (``NAME+SN(oracle)``): tables and the
# paper-table report tell the oracle from the paper's segmentation network by it
ORACLE_TAG = "(oracle)"

# An extractor is what a benchmark calls: (image (H,W,3) uint8, record) -> Features
Extractor = Callable[[np.ndarray, Mapping[str, Any]], Features]


class GroundTruthMasker(Identified):
    """The benchmark record's own class mask (``record["mask"]``: bool ``(H,W)`` or a callable returning it): an
    *oracle* segmentation network, exact where a real one errs.

    Args:
        dilate: margin in pixels.
    """

    def __init__(self, dilate: int = 0):
        if dilate < 0:
            raise ConfigError(f"dilate must be >= 0, got {dilate}")
        self.dilate = int(dilate)

    def __call__(self, record: Mapping[str, Any]) -> np.ndarray:
        if "mask" not in record:
            raise ConfigError(
                f"the +SN filter with masks 'gt' needs a benchmark with class masks; record {record.get('name')!r} "
                "has none. Give a mask source instead (semantic_filter=paper runs YOLOv8-seg; or a folder of "
                "predicted masks)."
            )
        m = record["mask"]
        m = m() if callable(m) else m
        return dilate_mask(np.asarray(m, bool), self.dilate)  # the per-image masks are in the cache's source key


class SemanticFilter(Identified):
    """``method`` whose keypoints avoid the masker's pixels.

    Args:
        method: any feature method.
        masker: :class:`GroundTruthMasker` (an oracle), or a :class:`~semavoid.masks.MaskSource`.
        mode: ``"filter"``: the method's top-k on the whole image without those on the mask (the paper's +SN: at
            most ``max_keypoints``, fewer when the top-k touch the mask); ``"refill"``: the top-k of the pixels off
            the mask (the budget filled elsewhere).
    """

    uses_masks = True  # the cache keys its entries on the mask too

    def __init__(self, method: FeatureMethod, masker: GroundTruthMasker | MaskSource, mode: str = "filter"):
        if mode not in MODES:
            raise ConfigError(f"+SN mode must be one of {list(MODES)}, got {mode!r}")
        if not callable(getattr(masker, "identity", None)):
            raise ConfigError(
                f"+SN masker {type(masker).__name__} has no identity(): the feature cache could not tell its masks "
                "apart; use GroundTruthMasker or a semavoid.masks.MaskSource"
            )
        self.method, self.masker, self.mode = method, masker, mode
        self.max_keypoints = method.max_keypoints
        self.metric = method.metric

    def __call__(self, image: np.ndarray, record: Mapping[str, Any]) -> Features:
        """Features of ``image`` (``(H,W,3)`` uint8 RGB) with none on the mask of ``record``."""
        rec = {"height": image.shape[0], "width": image.shape[1], **record, "image": image}
        mask = np.asarray(self.masker(rec), bool)
        if mask.shape != image.shape[:2]:
            raise DataError(f"+SN mask for {record.get('name')!r} is {mask.shape}, the image is {image.shape[:2]}")
        if self.mode == "refill":
            return self.method.extract(image, exclude=mask)
        feats = self.method.extract(image)
        keep = ~on_mask(feats.keypoints, mask)
        ranks = np.flatnonzero(keep) if feats.ranks is None else feats.ranks[keep]  # so a smaller budget filters alike
        return Features(
            feats.keypoints[keep], feats.scores[keep], np.ascontiguousarray(feats.descriptors[:, keep]), ranks
        )

    def identity(self) -> dict[str, Any]:
        """The wrapped method's identity plus, under ``semantic_filter``, this filter's own (derived from its
        constructor: the masker's identity and the mode), for the feature cache."""
        own = super().identity()
        return own.pop("method") | {"semantic_filter": own}


class PlainExtractor:
    """A feature method as an :data:`Extractor` (no filter)."""

    def __init__(self, method: FeatureMethod):
        self.method, self.max_keypoints, self.metric = method, method.max_keypoints, method.metric

    def __call__(self, image: np.ndarray, record: Mapping[str, Any]) -> Features:
        return self.method.extract(image)

    def identity(self) -> dict[str, Any]:
        """The method's identity: the adapter adds nothing to the features."""
        return self.method.identity()
