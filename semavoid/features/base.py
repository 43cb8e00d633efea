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
from ..utils import check_kwargs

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


class FeatureMethod(ABC):
    """A keypoint detector paired with a descriptor.

    ``extract(image, exclude)`` returns at most ``max_keypoints`` :class:`Features`. ``exclude`` (bool ``(H,W)``,
    True = never a keypoint) is how the ``+SN`` composition filters a method: every method honours it natively, so
    the budget is filled from the allowed pixels instead of leaving holes.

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

    def identity(self) -> dict[str, Any]:
        """Everything that changes the output (stored with cached features, so a stale cache is detected)."""
        return {"class": type(self).__qualname__, "max_keypoints": self.max_keypoints}


FEATURE_METHODS: dict[str, type[FeatureMethod]] = {}
F = TypeVar("F", bound=type[FeatureMethod])


def register_features(name: str) -> Callable[[F], F]:
    """Class decorator: make a :class:`FeatureMethod` buildable as ``{name: <name>, ...}``."""

    def deco(cls: F) -> F:
        if name in FEATURE_METHODS and FEATURE_METHODS[name] is not cls:
            raise ValueError(f"feature method {name!r} is already registered to {FEATURE_METHODS[name].__qualname__}")
        FEATURE_METHODS[name] = cls
        return cls

    return deco


def build_features(spec: Mapping[str, Any]) -> FeatureMethod:
    """Make a feature method from ``{name: <registered name>, **options}`` (``label`` and ``lightglue``, the name
    in tables and the LightGlue weights of ``matcher=lightglue``, are ignored here)."""
    kwargs = {k: v for k, v in dict(spec).items() if k not in ("label", "lightglue")}
    name = kwargs.pop("name", None)
    if name not in FEATURE_METHODS:
        raise ConfigError(f"unknown feature method {name!r}; registered: {', '.join(sorted(FEATURE_METHODS))}")
    cls = FEATURE_METHODS[name]
    check_kwargs(cls, kwargs, f"feature method {cls.__name__}")
    return cls(**kwargs)
