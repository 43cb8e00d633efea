"""Masks predicted at inference by a segmentation network: the ``+SN`` baseline's extra pass.

Two back-ends:

- ``ultralytics`` (the paper's +SN used YOLOv8-seg; ``pip install "semavoid[seg]"``): ``model`` is a weight file or
  name (``yolov8n-seg.pt``, downloaded by ultralytics on your machine; a local path works offline) or an
  architecture file (``yolov8n-seg.yaml``: an *untrained* network, for timing only);
- ``torch``: any module mapping ``(1,3,H,W)`` RGB in [0,1] to per-class logits ``(1,C,H',W')``, with ``labels``
  naming the C channels; :class:`LiteSegNet` (built here, no download) is the default, untrained unless ``weights``.

The record must carry the image (``record["image"]``, ``(H,W,3)`` uint8 RGB); ``semavoid-detect`` and the
evaluation's +SN filter pass it. ``untrained`` is True when the masks cannot mean anything, and the tools say so.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ..errors import ConfigError, DataError
from ..io.weights import read_weights, state_sha1
from .base import MaskSource, register_mask_source

__all__ = ["SegNetMaskSource", "LiteSegNet"]

COCO_PERSON_VEHICLES = ("background", "person", "bicycle", "car", "motorcycle", "bus", "truck")


def _block(cin: int, cout: int, stride: int) -> nn.Sequential:
    # depthwise-separable, as in the mobile segmentation networks an edge device would run
    return nn.Sequential(
        nn.Conv2d(cin, cin, 3, stride, 1, groups=cin, bias=False), nn.BatchNorm2d(cin), nn.ReLU6(inplace=True),
        nn.Conv2d(cin, cout, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU6(inplace=True),
    )  # fmt: skip


class LiteSegNet(nn.Module):
    """A small mobile-style encoder (stride 16) with a two-scale head: a stand-in segmentation cost on the CPU.

    Args:
        num_classes: output channels.
        width: channels of the first stage (doubling per stage).
    """

    def __init__(self, num_classes: int = len(COCO_PERSON_VEHICLES), width: int = 32):
        super().__init__()
        w = width
        self.stem = nn.Sequential(nn.Conv2d(3, w, 3, 2, 1, bias=False), nn.BatchNorm2d(w), nn.ReLU6(inplace=True))
        self.s4 = nn.Sequential(_block(w, 2 * w, 2), _block(2 * w, 2 * w, 1))
        self.s8 = nn.Sequential(_block(2 * w, 4 * w, 2), _block(4 * w, 4 * w, 1), _block(4 * w, 4 * w, 1))
        self.s16 = nn.Sequential(*[_block(4 * w if i == 0 else 8 * w, 8 * w, 2 if i == 0 else 1) for i in range(4)])
        self.head16 = nn.Conv2d(8 * w, num_classes, 1)
        self.head8 = nn.Conv2d(4 * w, num_classes, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(B,3,H,W)`` in [0,1] -> class logits ``(B,C,H/8,W/8)``."""
        f8 = self.s8(self.s4(self.stem(x)))
        out16 = F.interpolate(self.head16(self.s16(f8)), size=f8.shape[-2:], mode="bilinear", align_corners=False)
        return out16 + self.head8(f8)


@register_mask_source("segnet")
class SegNetMaskSource(MaskSource):
    """Class masks from a segmentation network run on the record's image.

    Args:
        avoid: class names to avoid (validated against the network's labels).
        backend: ``"ultralytics"`` or ``"torch"``.
        model: ultralytics weight/architecture name or path; for ``torch``, a module or None (a :class:`LiteSegNet`).
        labels: ``torch`` back-end: the name of each output channel.
        weights: ``torch`` back-end: a state-dict file for the module (None: untrained).
        confidence: ultralytics detection confidence threshold.
        device: where the network runs.
        dilate: mask margin in pixels.
        cpu_nms_fallback: ultralytics back-end, when torchvision's compiled ops do not load (a CUDA torchvision
            wheel next to a CPU torch): run ultralytics' pure-torch NMS instead of failing
            (see :func:`semavoid.masks.yolo.ensure_torchvision`).
    """

    def __init__(
        self,
        avoid: Sequence[str] = ("person",),
        backend: str = "torch",
        model: Any = None,
        labels: Sequence[str] = COCO_PERSON_VEHICLES,
        weights: str | None = None,
        confidence: float = 0.25,
        device: str = "cpu",
        dilate: int = 0,
        cpu_nms_fallback: bool = False,
    ):
        self.backend, self.device, self.confidence = backend, torch.device(device), float(confidence)
        if backend == "ultralytics":
            from .yolo import YoloSegmenter

            self.net = YoloSegmenter(str(model or "yolov8n-seg.pt"), confidence, device, cpu_nms_fallback)
            self.untrained = self.net.untrained
            self._labels = tuple(self.net.ids)
        elif backend == "torch":
            self._labels = tuple(labels)
            self.net = model if isinstance(model, nn.Module) else LiteSegNet(len(self._labels))
            self.untrained = weights is None and not isinstance(model, nn.Module)
            if weights is not None:
                try:
                    self.net.load_state_dict(read_weights(weights, "segmentation network"))
                except RuntimeError as exc:
                    raise DataError(
                        f"segmentation weights {weights} do not fit the network: {str(exc)[:300]}"
                    ) from None
            self.net.eval().to(self.device)
        else:
            raise ConfigError(f"backend must be 'ultralytics' or 'torch', got {backend!r}")
        super().__init__(avoid, dilate)
        # the weights as loaded, before anything runs (an ultralytics predictor may fuse the layers)
        self._weights_sha1 = self.net.weights_sha1 if backend == "ultralytics" else state_sha1(self.net)

    def identity_extra(self) -> dict[str, Any]:
        """The network's class, its weights' digest and the channel (torch) or class id (ultralytics) of each
        avoided class."""
        ultralytics = self.backend == "ultralytics"
        classes = {a: self.net.ids[a] if ultralytics else self._labels.index(a) for a in self.avoid}
        net = f"{type(self.net).__module__}.{type(self.net).__qualname__}"
        return {"network": net, "weights_sha1": self._weights_sha1, "classes": classes}

    @property
    def class_names(self) -> tuple[str, ...]:
        return self._labels

    def class_mask(self, record: Mapping[str, Any]) -> np.ndarray:
        image = record.get("image")
        if image is None:
            raise DataError(f"SegNetMaskSource needs the image in the record ({record.get('name')!r} has none)")
        h, w = image.shape[:2]
        if self.backend == "ultralytics":
            return self.net(image, self.avoid)
        ids = [self._labels.index(a) for a in self.avoid]
        with torch.no_grad():
            x = torch.from_numpy(np.ascontiguousarray(image)).to(self.device).permute(2, 0, 1)[None].float() / 255
            logits = F.interpolate(self.net(x), size=(h, w), mode="bilinear", align_corners=False)
        return torch.isin(logits.argmax(1)[0], torch.tensor(ids, device=logits.device)).cpu().numpy()
