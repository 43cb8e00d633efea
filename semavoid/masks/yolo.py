"""The ultralytics back-end of :class:`~semavoid.masks.SegNetMaskSource`: YOLO instance segmentation (the paper's +SN).

Kept apart from ``segnet.py`` because it deals with two things that have nothing to do with masks: which weights
the user has (a local file, a name ultralytics downloads, or an architecture file for an untrained network), and
a torchvision wheel that does not match the installed torch build.
"""

from __future__ import annotations

import logging
import os
from typing import Any

import numpy as np
from torch import nn

from .._torchvision import compiled_ops_missing, guard_import
from ..errors import DataError, MissingResourceError
from ..io.weights import state_sha1
from ..utils import require

__all__ = ["YoloSegmenter", "ensure_torchvision", "load_yolo"]

log = logging.getLogger(__name__)

TORCHVISION_FIX = (
    "torchvision's compiled ops (NMS) failed to load: the installed torchvision does not match this torch build "
    "(typically PyPI's CUDA wheel next to a CPU torch). Install the matching build, e.g. `pip install torchvision "
    "--index-url https://download.pytorch.org/whl/cpu` for a CPU torch, or set cpu_nms_fallback=true to run "
    "ultralytics' own pure-torch NMS instead"
)


def ensure_torchvision(cpu_nms_fallback: bool = False) -> str:
    """Check that ultralytics' NMS can run; returns ``"native"`` or ``"fallback"``.

    ultralytics runs ``torchvision.ops.nms`` for NMS-based models (YOLOv8-seg). When torchvision's compiled ops did
    not load (see :mod:`semavoid._torchvision`), this either says how to fix the install (a
    :class:`MissingResourceError`) or, with ``cpu_nms_fallback``, routes ``torchvision.ops.nms`` (for the whole
    process) to ultralytics' own pure-torch ``TorchNMS.nms`` (ultralytics >= 8.3.190), with a warning. It is meant
    to agree with torchvision's; ultralytics has had reports of differences, so prefer the matching torchvision.
    """
    guard_import()
    try:
        import torchvision
    except ImportError:
        raise MissingResourceError('ultralytics needs torchvision: pip install "semavoid[seg]"') from None
    if not compiled_ops_missing():
        return "native"
    if not cpu_nms_fallback:
        raise MissingResourceError(TORCHVISION_FIX)
    TorchNMS = require("ultralytics.utils.nms", "cpu_nms_fallback (TorchNMS, ultralytics >= 8.3.190)").TorchNMS
    if torchvision.ops.nms is not TorchNMS.nms:
        log.warning("torchvision's compiled ops are unavailable: YOLO's NMS runs ultralytics' pure-torch TorchNMS")
        torchvision.ops.nms = TorchNMS.nms
    return "fallback"


def _coco_names() -> dict[int, str]:
    u = require("ultralytics.utils", "COCO's class names")
    return {int(k): str(v) for k, v in u.YAML.load(u.ROOT / "cfg" / "datasets" / "coco.yaml")["names"].items()}


def load_yolo(model: str, task: str, cpu_nms_fallback: bool = False) -> tuple[Any, dict[str, int], bool]:
    """An ultralytics model, its class ids by name, and whether it is untrained (built from an architecture file).

    Args:
        model: weight file or name (``yolov8n-seg.pt``: ultralytics downloads it; a local path works offline), or an
            architecture file (``yolov8n-seg.yaml``: random weights, for timing and tests; an 80-class one is given
            COCO's names, the classes its config was written for).
        task: ``"segment"`` or ``"detect"``.
        cpu_nms_fallback: see :func:`ensure_torchvision`.
    """
    YOLO = require("ultralytics", "backend=ultralytics (the YOLO masks)").YOLO
    untrained = model.endswith((".yaml", ".yml"))
    if (os.sep in model or model.startswith(".")) and not os.path.isfile(model):
        raise MissingResourceError(f"ultralytics {'architecture' if untrained else 'weights'} file {model} not found")
    ensure_torchvision(cpu_nms_fallback)
    try:
        net = YOLO(model, task=task)
    except (ConnectionError, OSError) as exc:
        raise MissingResourceError(
            f"could not load ultralytics model {model!r} ({str(exc).strip()[:200]}); offline, download the "
            "weights on a connected machine (ultralytics' GitHub releases) and pass their local path"
        ) from None
    names = {int(k): str(v) for k, v in net.names.items()}
    if untrained and len(names) == 80 and all(v.isdigit() for v in names.values()):
        names = _coco_names()  # a config built without weights only numbers its classes
    return net, {v: k for k, v in names.items()}, untrained


def _weights_digest(net: Any, model: str) -> str:
    """SHA-1 of the network's tensors, or for an exported model (no torch module) its file's path, size and mtime."""
    if isinstance(getattr(net, "model", None), nn.Module):
        return state_sha1(net.model)
    st = os.stat(model)
    return f"file:{os.path.abspath(model)}:{st.st_size}:{st.st_mtime_ns}"


class YoloSegmenter:
    """An ultralytics YOLO segmentation model: RGB image -> union of the instance masks of some classes.

    Args:
        model: see :func:`load_yolo`.
        confidence: detection confidence threshold.
        device: ``"cpu"``, ``"cuda"``, ``"cuda:1"``...
        cpu_nms_fallback: see :func:`ensure_torchvision`.
    """

    def __init__(self, model: str, confidence: float, device: str, cpu_nms_fallback: bool = False):
        self.net, self.ids, self.untrained = load_yolo(model, "segment", cpu_nms_fallback)
        self.model, self.confidence, self.device = model, float(confidence), device
        self.weights_sha1 = _weights_digest(self.net, model)  # as loaded: before a predictor may fuse the layers

    def __call__(self, image: np.ndarray, avoid: tuple[str, ...]) -> np.ndarray:
        """``image`` ``(H,W,3)`` uint8 RGB -> bool ``(H,W)``: the union of every instance of ``avoid``."""
        h, w = image.shape[:2]
        bgr = np.ascontiguousarray(image[..., ::-1])  # ultralytics reads numpy arrays as OpenCV BGR
        res = self.net.predict(
            bgr, conf=self.confidence, classes=[self.ids[a] for a in avoid], retina_masks=True, verbose=False,
            device=self.device,
        )  # fmt: skip
        masks = res[0].masks
        if masks is None:
            return np.zeros((h, w), bool)
        out = masks.data.cpu().numpy().astype(bool).any(0)
        if out.shape != (h, w):
            raise DataError(f"ultralytics returned masks of shape {out.shape} for an image of {(h, w)}")
        return out
