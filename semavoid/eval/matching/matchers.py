"""Matchers: what turns the features of two images into index pairs (``matcher=mnn | lightglue`` in ``semavoid-eval``).

Every matching benchmark calls :meth:`Matcher.match` only, so a new matcher is one :class:`Matcher` subclass and a
builder registered with :func:`register_matcher` under the name its ``conf/matcher/<name>.yaml`` gives; its config
is validated against a dataclass schema, so a misspelt option fails before any extraction.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import numpy as np

from ...errors import ConfigError
from ...features import FeatureMethod, Features
from ...identity import Identified
from ...io.images import load_rgb
from ...registry import Registry
from ..core.cache import FeatureCache
from ..core.registry import validated_config
from .mnn import mutual_nn_match

__all__ = [
    "Matcher", "MutualNNMatcher", "MNNConfig", "MATCHERS", "MatcherEntry", "register_matcher", "build_matcher",
    "image_size",
]  # fmt: skip

# (W, H) of an image, as FeatureCache.image_size returns it
ImageSize = tuple[int, int]


def image_size(cache: FeatureCache, name: str, path: str | Path) -> ImageSize:
    """``(W, H)`` of image ``name`` from the cache (what a matcher's ``size`` is), reading ``path`` only when the
    cache has none."""
    size = cache.image_size(name)
    if size is None:
        img = load_rgb(path)
        size = (img.shape[1], img.shape[0])
    return size


class Matcher(Identified, ABC):
    """Index pairs between the features of two images. :meth:`identity` (written to the benchmark's ``info.json``
    and guarding ``matches.h5``) is derived from the constructor's arguments, plus the registered name.

    Attributes:
        name: the registered name (``conf/matcher/<name>.yaml``).
        config: the ``matcher`` config :func:`build_matcher` made it from (None for one built directly), so that
            the same matcher can be built for another feature method.
    """

    name: ClassVar[str]
    config: dict[str, Any] | None = None

    @abstractmethod
    def match(self, f0: Features, f1: Features, size0: ImageSize, size1: ImageSize) -> np.ndarray:
        """Match the features of two images.

        Args:
            f0: features of image 0 (``N0`` keypoints).
            f1: features of image 1 (``N1`` keypoints).
            size0: ``(W, H)`` of image 0, the pixels its keypoints refer to.
            size1: ``(W, H)`` of image 1.

        Returns:
            ``(M,2)`` int64 pairs ``(i0, i1)`` of indices into ``f0`` and ``f1``.
        """

    def identity_extra(self) -> dict[str, Any]:
        """The registered name."""
        return {"name": self.name}

    @property
    def label(self) -> str:
        """Short name for tables and ``results.json`` (e.g. ``mnn``, ``lightglue:disk``)."""
        return self.name


@dataclass
class MNNConfig:
    """``matcher`` section of ``matcher=mnn`` (the distance is the descriptor's, L2 or Hamming).

    Attributes:
        ratio: None (the paper's plain cross-check) or Lowe's ratio test in both directions
            (:func:`~semavoid.eval.matching.mnn.mutual_nn_match`), e.g. 0.9.
    """

    name: str = "mnn"
    ratio: float | None = None

    def __post_init__(self) -> None:
        if self.ratio is not None and not 0 < self.ratio <= 1:
            raise ConfigError(f"matcher.ratio must be null or in (0, 1], got {self.ratio}")


class MutualNNMatcher(Matcher):
    """Brute-force mutual nearest neighbours of the descriptors (:func:`~semavoid.eval.matching.mnn.mutual_nn_match`),
    the matcher of every benchmark in the paper.

    Args:
        metric: ``"l2"`` or ``"hamming"``, the feature method's ``metric``.
        ratio: None, or the ratio test's threshold.
    """

    name = "mnn"

    def __init__(self, metric: str = "l2", ratio: float | None = None):
        self.metric = str(metric)
        self.ratio = None if ratio is None else float(ratio)

    def match(self, f0: Features, f1: Features, size0: ImageSize, size1: ImageSize) -> np.ndarray:
        return mutual_nn_match(f0.descriptors, f1.descriptors, self.metric, self.ratio)

    @property
    def label(self) -> str:
        return self.name if self.ratio is None else f"{self.name}(ratio {self.ratio:g})"


# builder(validated config, feature method, features config mapping) -> Matcher
MatcherBuilder = Callable[[Any, FeatureMethod, Mapping[str, Any]], Matcher]


class MatcherEntry(NamedTuple):
    """A registered matcher: the dataclass of its config and its builder."""

    schema: type
    build: MatcherBuilder


# entry-point group ``semavoid.matchers``; LightGlue is imported on the registry's first read, not with this module
MATCHERS: Registry[MatcherEntry] = Registry(
    "matcher", origin=lambda entry: entry.build, builtins=("semavoid.eval.matching.lightglue",)
)


def register_matcher(name: str, schema: type) -> Callable[[MatcherBuilder], MatcherBuilder]:
    """Decorator registering ``build(conf, method, features_spec) -> Matcher`` as ``matcher=<name>``.

    Args:
        name: the matcher's name, the ``name`` key of its config.
        schema: dataclass of its config (``conf`` is an instance); unknown keys are refused.
    """

    def deco(build: MatcherBuilder) -> MatcherBuilder:
        MATCHERS.add(name, MatcherEntry(schema, build))
        return build

    return deco


@register_matcher("mnn", MNNConfig)
def _build_mnn(conf: MNNConfig, method: FeatureMethod, spec: Mapping[str, Any]) -> Matcher:
    return MutualNNMatcher(method.metric, conf.ratio)


def build_matcher(
    conf: Mapping[str, Any] | None, method: FeatureMethod, spec: Mapping[str, Any] | None = None
) -> Matcher:
    """The matcher ``conf`` names, for the features of ``method``.

    Args:
        conf: the ``matcher`` config, ``{name: mnn | lightglue, **options}``; None is ``mnn``.
        method: the compared feature method (its metric; the LightGlue weights trained for it).
        spec: its features config (``lightglue: <weights>`` there names the LightGlue weights).

    Raises:
        ConfigError: an unknown matcher or option, or options the matcher refuses (one line, with the valid ones).
    """
    conf = dict(conf or {"name": "mnn"})
    name = conf.get("name")
    schema, build = MATCHERS.lookup(name)
    matcher = build(validated_config(schema, conf, f"matcher {name}"), method, dict(spec or {}))
    matcher.config = conf
    return matcher
