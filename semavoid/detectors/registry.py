"""Detectors by name (a :class:`~semavoid.registry.Registry`, entry-point group ``semavoid.detectors``):
``register_detector`` adds one, ``build_detector`` makes one from a config mapping."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from ..registry import Registry
from ..utils import check_kwargs
from .base import Detector
from .weights import load_detector_weights

__all__ = ["DETECTORS", "register_detector", "build_detector", "detector_spec_without_weights"]

DETECTORS: Registry[type[Detector]] = Registry("detector", Detector)
D = TypeVar("D", bound=type[Detector])


def register_detector(name: str) -> Callable[[D], D]:
    """Class decorator: make a :class:`Detector` subclass buildable as ``{name: <name>, ...}``."""
    return DETECTORS.register(name)


def build_detector(spec: Mapping[str, Any], *, load_weights: bool = True) -> Detector:
    """Make a detector from ``{name|_target_: ..., weights: null|name|path, **constructor kwargs}``.

    Unknown constructor arguments fail with the list of valid ones (no silent typos). ``weights`` (a file path or a
    name in the class's ``named_weights``) is loaded after construction unless ``load_weights`` is False; options the
    config leaves out default to what the weight name implies (:meth:`Detector.options_for_weights`).
    """
    cls, kwargs = DETECTORS.resolve(spec)
    weights = kwargs.pop("weights", None)
    if weights is not None:  # a weight name may imply options (ALIKED's model_name); the config's own win
        kwargs = {**cls.options_for_weights(str(weights)), **kwargs}
    check_kwargs(cls, kwargs, f"detector {cls.__name__}", extra=("weights",))
    det = cls(**kwargs)
    if weights is not None and load_weights:
        load_detector_weights(det, str(weights))
    return det


def detector_spec_without_weights(spec: Mapping[str, Any]) -> dict[str, Any]:
    """The same detector config with ``weights`` removed (a randomly initialised network)."""
    return {k: v for k, v in spec.items() if k != "weights"}
