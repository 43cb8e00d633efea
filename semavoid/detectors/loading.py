"""``load_detector``: one call from a trained student, an exported file or a pretrained name to a ready detector."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from ..errors import DataError, MissingResourceError
from .base import Detector
from .io import extract_state_dict, load_state_into, read_state_dict, weights_module
from .registry import DETECTORS, build_detector, detector_spec_without_weights

__all__ = ["load_detector", "read_detector_file", "spec_sidecar", "SPEC_KEY"]

SPEC_KEY = "semavoid_spec"  # safetensors metadata key / sidecar content: the detector config without weights


def spec_sidecar(path: str | os.PathLike) -> Path:
    """The JSON file next to an exported state dict that names its architecture (``student.pt`` -> ``student.json``)."""
    return Path(path).with_suffix(".json")


def read_detector_file(path: Path) -> tuple[dict[str, torch.Tensor], dict[str, Any] | None]:
    """State dict and, when the file or its sidecar says, the detector spec."""
    if path.suffix == ".safetensors":
        from safetensors import safe_open

        try:
            with safe_open(str(path), framework="pt") as f:
                meta = f.metadata() or {}
                state = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118  (safe_open has no __iter__)
            spec = json.loads(meta[SPEC_KEY]) if SPEC_KEY in meta else None
        except Exception as exc:  # SafetensorError, JSONDecodeError
            raise DataError(f"cannot read {path} as safetensors with a semavoid spec: {exc}") from None
        return state, spec
    obj = read_state_dict(path)
    spec = None
    if isinstance(obj, dict) and isinstance(obj.get("hyper_parameters"), dict):  # a DistillationModule checkpoint
        spec = obj["hyper_parameters"].get("student_spec")
    if spec is None and spec_sidecar(path).is_file():
        try:
            spec = json.loads(spec_sidecar(path).read_text())
        except json.JSONDecodeError as exc:
            raise DataError(f"{spec_sidecar(path)} is not valid JSON ({exc}); fix or delete it") from None
    return extract_state_dict(obj), spec


def _infer(state: Mapping[str, torch.Tensor], path: Path) -> Detector:
    """The registered detector (default options) whose weight layout is exactly ``state``'s."""
    keys = set(state)
    for _, cls in sorted(DETECTORS.items()):
        try:
            det = cls()
        except Exception:  # needs arguments: cannot be a candidate without a spec
            continue
        for target in {id(weights_module(det)): weights_module(det), id(det): det}.values():
            own = target.state_dict()
            if set(own) == keys and all(own[k].shape == state[k].shape for k in keys):
                return det
    raise DataError(
        f"{path} holds a state dict without an architecture and no registered detector with default options has its "
        f"{len(keys)} keys; pass detector={{'name': ..., options}} (registered: {', '.join(sorted(DETECTORS))})"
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
    """
    if isinstance(source, Mapping):
        return build_detector(source).eval().to(device)
    path = Path(os.path.expanduser(str(source)))
    if path.is_file():
        state, spec = read_detector_file(path)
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
