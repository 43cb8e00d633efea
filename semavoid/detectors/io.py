"""Loading and saving detector weights: local files, packaged files and URLs through the torch hub cache.

Every file is read with ``torch.load(..., weights_only=True)``: a file that needs arbitrary unpickling is refused.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

import torch
from torch import nn

from ..errors import DataError, MissingResourceError
from .base import Detector

__all__ = [
    "load_detector_weights", "read_state_dict", "read_weights", "extract_state_dict", "weights_module", "hub_cache_dir"
]  # fmt: skip

PACKAGE_PREFIX = "package:"


def hub_cache_dir() -> Path:
    """Directory where downloaded weights are cached (``$TORCH_HOME/hub/checkpoints``)."""
    return Path(torch.hub.get_dir()) / "checkpoints"


def weights_module(detector: Detector) -> nn.Module:
    """The sub-module whose ``state_dict`` uses the weight files' key layout (the detector itself by default)."""
    target = getattr(detector, "weights_target", None)
    return target() if callable(target) else detector


def read_state_dict(path: str | os.PathLike) -> Any:
    """``torch.load`` a file safely (``weights_only=True``) with a readable error for pickled objects."""
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise MissingResourceError(f"weight file not found: {path}") from None
    except Exception as exc:  # UnpicklingError and friends
        raise DataError(
            f"refusing to load {path}: it is not a plain tensor file readable with weights_only=True ({exc}). "
            "semavoid never unpickles arbitrary objects; re-save the weights as a state dict."
        ) from None


def extract_state_dict(obj: Any, prefixes: tuple[str, ...] = ("student.",)) -> dict[str, torch.Tensor]:
    """A plain state dict from a state dict, a ``{"state_dict": ...}`` wrapper or a Lightning checkpoint.

    For a checkpoint of the DistillationModule, the entries under ``student.`` are returned with the prefix removed.
    """
    if isinstance(obj, dict) and "state_dict" in obj and isinstance(obj["state_dict"], dict):
        obj = obj["state_dict"]
    if not isinstance(obj, dict) or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise DataError("the file holds no state dict (a mapping of parameter names to tensors)")
    for prefix in prefixes:
        sub = {k[len(prefix) :]: v for k, v in obj.items() if k.startswith(prefix)}
        if sub:
            return sub
    return obj


def load_state_into(detector: Detector, state: dict[str, torch.Tensor], origin: str) -> None:
    """Load ``state`` strictly into ``detector`` (its weights module, or the whole wrapper); DataError otherwise."""
    target = weights_module(detector)
    # A state dict of the whole Detector wrapper is accepted too (e.g. "net." keys for a wrapped network).
    wrapper_keys = set(detector.state_dict())
    if target is not detector and set(state) == wrapper_keys:
        target = detector
    try:
        missing, unexpected = target.load_state_dict(state, strict=False)
    except RuntimeError as exc:  # shape mismatches raise even when strict=False
        raise DataError(f"weights from {origin} do not fit {type(detector).__name__}: {str(exc)[:500]}") from None
    if missing or unexpected:
        raise DataError(
            f"weights from {origin} do not fit {type(detector).__name__}: "
            f"{len(missing)} missing key(s) (e.g. {missing[:3]}), {len(unexpected)} unexpected (e.g. {unexpected[:3]})"
        )


def _from_sources(sources: list[str], name: str) -> tuple[dict[str, torch.Tensor], str]:
    urls = [s for s in sources if not s.startswith(PACKAGE_PREFIX)]
    for src in sources:
        if src.startswith(PACKAGE_PREFIX):
            pkg, _, rel = src[len(PACKAGE_PREFIX) :].partition("/")
            path = resources.files(pkg).joinpath(rel)
            if path.is_file():
                with resources.as_file(path) as p:
                    return extract_state_dict(read_state_dict(p)), str(p)
    if not urls:
        raise MissingResourceError(f"packaged weights {name!r} are missing from the installation ({sources})")
    cache = hub_cache_dir()
    filename = os.path.basename(urlparse(urls[-1]).path)
    cached = cache / filename
    if cached.is_file():
        return extract_state_dict(read_state_dict(cached)), str(cached)
    errors = []
    for url in urls:
        try:
            state = torch.hub.load_state_dict_from_url(
                url, model_dir=str(cache), map_location="cpu", weights_only=True, file_name=filename
            )
            return extract_state_dict(state), url
        except Exception as exc:  # offline, 404, proxy ...
            errors.append(f"{url}: {type(exc).__name__}")
    raise MissingResourceError(
        f"weights {name!r} ({filename}) are not cached and could not be downloaded ({'; '.join(errors)}). "
        f"Download {urls[-1]} on a machine with internet and put it at {cached} "
        f"(or pass the file's path as the weights)."
    )


def read_weights(source: str, name: str) -> dict[str, torch.Tensor]:
    """A state dict from a local file or an ``http(s)`` URL (through the torch hub cache; offline, the error says
    where to put the file). ``name`` names the weights in that error."""
    if urlparse(str(source)).scheme in ("http", "https"):
        return _from_sources([str(source)], name)[0]
    return extract_state_dict(read_state_dict(source), prefixes=())


def load_detector_weights(detector: Detector, weights: str) -> str:
    """Load ``weights`` into ``detector`` strictly and return where they came from.

    Args:
        detector: the detector to fill.
        weights: a file path (state dict, exported student, or Lightning checkpoint of the DistillationModule), or
            a name from ``type(detector).named_weights`` (fetched through the torch hub cache).

    Raises:
        MissingResourceError: no such file, unknown name, or not cached while offline (the message names the file,
            the URL and the cache directory).
        DataError: unsafe/unsupported file, or keys that do not fit.
    """
    named = type(detector).named_weights
    path = Path(os.path.expanduser(weights))
    if path.is_file():
        state, origin = extract_state_dict(read_state_dict(path)), str(path)
    elif weights in named:
        state, origin = _from_sources(list(named[weights]), weights)
    else:
        known = ", ".join(sorted(named)) or "none"
        raise MissingResourceError(
            f"weights {weights!r}: no such file, and not a weight name of {type(detector).__name__} (known: {known})"
        )
    load_state_into(detector, state, origin)
    return origin
