"""``load_detector``: one call from a trained student, an exported file or a pretrained name to a ready detector."""

from __future__ import annotations

import os
from collections.abc import Mapping
from functools import cache
from pathlib import Path
from typing import Any

import torch

from ..errors import DataError, MissingResourceError
from ..io.weights import read_weight_file
from .base import Detector
from .registry import DETECTORS, build_detector, detector_spec_without_weights
from .weights import load_state_into, weights_module

__all__ = ["load_detector"]


@cache
def _layouts(cls: type[Detector]) -> tuple[dict[str, tuple[int, ...]], ...]:
    """The key layouts (name -> shape) of ``cls`` with default options: its weights module's and its own.

    Built on the meta device, so no memory is allocated and no weights are initialised.
    """
    try:
        with torch.device("meta"):
            det = cls()
    except Exception:  # needs arguments: cannot be a candidate without a spec
        return ()
    targets = {id(weights_module(det)): weights_module(det), id(det): det}.values()
    return tuple({k: tuple(v.shape) for k, v in t.state_dict().items()} for t in targets)


def _infer(state: Mapping[str, torch.Tensor], path: Path) -> Detector:
    """The registered detector (default options) whose weight layout is exactly ``state``'s."""
    shapes = {k: tuple(v.shape) for k, v in state.items()}
    for name, cls in sorted(DETECTORS.items()):
        if any(layout == shapes for layout in _layouts(cls)):
            return build_detector({"name": name}, load_weights=False)
    raise DataError(
        f"{path} holds a state dict without an architecture and no registered detector with default options has its "
        f"{len(shapes)} keys; pass detector={{'name': ..., options}} (registered: {', '.join(sorted(DETECTORS))})"
    )


def load_detector(
    source: str | os.PathLike | Mapping[str, Any],
    *,
    detector: Mapping[str, Any] | None = None,
    device: str | torch.device = "cpu",
) -> Detector:
    """A detector in eval mode, ready for ``detect(images, num_keypoints)``.

    Args:
        source: a Lightning checkpoint of the DistillationModule (its student), an exported ``.pth`` (with its
            ``.json`` sidecar, or in a layout one registered detector has) or ``.safetensors``, a weight name any
            registered detector knows (kornia's ``L-upright``, ``L-C4-v2``, ..., or ``demo-teacher``), or a detector
            config mapping ``{name: ..., weights: ...}``.
        detector: the architecture when the file does not say (``{name: dedode_l}``); overrides what it says.
        device: where the detector goes.

    Raises:
        MissingResourceError: no such file or name. DataError: the weights do not fit.

    Example:
        >>> import torch
        >>> from semavoid import load_detector
        >>> det = load_detector("demo-teacher")  # shipped with the package: no download
        >>> images = torch.rand(2, 3, 64, 96)  # RGB in [0, 1]
        >>> det(images).shape  # logits (B,1,H,W) at the input resolution
        torch.Size([2, 1, 64, 96])
        >>> keypoints, scores = det.detect(images, 100)
        >>> keypoints.shape, scores.shape
        (torch.Size([2, 100, 2]), torch.Size([2, 100]))
    """
    if isinstance(source, Mapping):
        return build_detector(source).eval().to(device)
    path = Path(os.path.expanduser(str(source)))
    if path.is_file():
        state, spec = read_weight_file(path)
        if detector is not None:
            spec = dict(detector)
        det = build_detector(detector_spec_without_weights(spec), load_weights=False) if spec else _infer(state, path)
        load_state_into(det, state, str(path))
        return det.eval().to(device)
    owners = [name for name, cls in sorted(DETECTORS.items()) if str(source) in cls.named_weights]
    if detector is not None or owners:
        spec = {**(dict(detector) if detector is not None else {"name": owners[0]}), "weights": str(source)}
        return build_detector(spec).eval().to(device)
    known = sorted({w for cls in DETECTORS.values() for w in cls.named_weights})
    raise MissingResourceError(f"{source!r} is neither a file nor a known weight name (known: {', '.join(known)})")
