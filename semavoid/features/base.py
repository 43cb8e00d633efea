"""The feature-method protocol: an RGB image -> keypoints, scores and descriptors (the hloc layout).

Every benchmark talks to a :class:`FeatureMethod` only, so a semavoid detector with a descriptor, an OpenCV
baseline and a ``+SN`` composition of either are interchangeable. Methods are registered by name and built from a
config mapping with unknown options refused (a typo never silently falls back to a default).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, TypeVar

import numpy as np

from ..errors import ConfigError
from ..identity import Identified
from ..registry import Registry

__all__ = ["Features", "FeatureMethod", "FEATURE_METHODS", "register_features", "build_features"]


@dataclass
class Features:
    """Local features of one image, sorted by descending score.

    Attributes:
        keypoints: ``(N,2)`` float32 ``(x, y)`` pixels (pixel centres at integers).
        scores: ``(N,)`` float32, descending.
        descriptors: ``(D,N)`` (float32, or uint8 for binary descriptors); ``D = 0`` for a detector without one.
        ranks: optional ``(N,)`` int, each keypoint's rank before a filter dropped some (the +SN ``filter`` mode):
            :meth:`top` then means "the top-k, less those dropped", as detecting with budget k and filtering would.
    """

    keypoints: np.ndarray
    scores: np.ndarray
    descriptors: np.ndarray
    ranks: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.keypoints)
        if self.keypoints.shape != (n, 2) or self.scores.shape != (n,):
            raise ValueError(
                f"keypoints must be (N,2) and scores (N,), got {self.keypoints.shape}, {self.scores.shape}"
            )
        if self.descriptors.ndim != 2 or self.descriptors.shape[1] != n:
            raise ValueError(f"descriptors must be (D,{n}), got {self.descriptors.shape}")
        if self.ranks is not None and self.ranks.shape != (n,):
            raise ValueError(f"ranks must be ({n},), got {self.ranks.shape}")

    def __len__(self) -> int:
        return len(self.keypoints)

    def top(self, k: int) -> Features:
        """The ``k`` best (a prefix, since features are sorted); after a filter, those of the unfiltered top-k that
        it kept (possibly fewer than k)."""
        n = k if self.ranks is None else int(np.searchsorted(self.ranks, k))  # ranks ascend: kept in score order
        ranks = None if self.ranks is None else self.ranks[:n]
        return Features(self.keypoints[:n], self.scores[:n], self.descriptors[:, :n], ranks)

    @staticmethod
    def sorted(keypoints: np.ndarray, scores: np.ndarray, descriptors: np.ndarray, k: int) -> Features:
        """The ``k`` highest-scoring of unsorted features (stable for ties)."""
        order = np.argsort(-scores, kind="stable")[:k]
        return Features(
            np.ascontiguousarray(keypoints[order], np.float32),
            np.ascontiguousarray(scores[order], np.float32),
            np.ascontiguousarray(descriptors[:, order]),
        )


class FeatureMethod(Identified, ABC):
    """A keypoint detector paired with a descriptor.

    ``extract(image, exclude)`` returns at most ``max_keypoints`` :class:`Features`. ``exclude`` (bool ``(H,W)``,
    True = never a keypoint) is how the ``+SN`` composition filters a method: every method honours it natively, so
    the budget is filled from the allowed pixels instead of leaving holes. :meth:`identity` (what the feature cache
    stores and checks) is derived from the constructor's arguments (:class:`~semavoid.identity.Identified`).

    Attributes:
        metric: descriptor distance, ``"l2"`` or ``"hamming"``.
        max_keypoints: the budget.
    """

    metric: ClassVar[Literal["l2", "hamming"]] = "l2"

    def __init__(self, max_keypoints: int):
        if int(max_keypoints) < 1:
            raise ConfigError(f"max_keypoints must be >= 1, got {max_keypoints}")
        self.max_keypoints = int(max_keypoints)

    @abstractmethod
    def extract(self, image: np.ndarray, exclude: np.ndarray | None = None) -> Features:
        """Features of ``image`` (``(H,W,3)`` uint8 RGB); ``exclude`` bool ``(H,W)`` or None."""


# entry-point group ``semavoid.features``
FEATURE_METHODS: Registry[type[FeatureMethod]] = Registry("feature method", FeatureMethod, group="semavoid.features")
F = TypeVar("F", bound=type[FeatureMethod])


def register_features(name: str) -> Callable[[F], F]:
    """Class decorator: make a :class:`FeatureMethod` buildable as ``{name: <name>, ...}``."""
    return FEATURE_METHODS.register(name)


def build_features(spec: Mapping[str, Any]) -> FeatureMethod:
    """Make a feature method from ``{name: <registered name> | _target_: <class>, **options}`` (``label`` and
    ``lightglue``, the name in tables and the LightGlue weights of ``matcher=lightglue``, are ignored here)."""
    return FEATURE_METHODS.build(spec, ignore=("label", "lightglue"))
