"""A small multi-scale CNN detector that trains in minutes on a CPU."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .base import Detector
from .registry import register_detector

__all__ = ["TinyCNN"]


def _conv(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1), nn.ReLU(inplace=True))


def _fuse(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 1), nn.ReLU(inplace=True))


@register_detector("tiny_cnn")
class TinyCNN(Detector):
    """A four-scale encoder-decoder (1, 1/2, 1/4, 1/8 resolution) with skip connections; no normalisation layers.

    The full-resolution stages are single convolutions and the work happens at 1/2 and below, so a step costs
    little on a CPU; the receptive field (about 90 px) sees an object's colour, texture and outline around a pixel.
    ``width=16`` has 146,657 parameters.

    Args:
        width: channels at full resolution (doubled at 1/2, quadrupled below).
    """

    size_multiple = 8
    named_weights = {
        # Fitted to the classical Hessian teacher on the synthetic scenes by `semavoid +recipe=fit_demo_teacher`.
        "demo-teacher": ["package:semavoid/assets/demo_teacher.pt"],
        # The demo's student (`semavoid +recipe=demo`, seed 0): the teacher self-distilled to avoid `person`.
        "demo-student": ["package:semavoid/assets/demo_student.pt"],
    }

    def __init__(self, width: int = 16):
        super().__init__(mean=(0.5, 0.5, 0.5), std=(0.25, 0.25, 0.25))
        w = int(width)
        self.width = w
        self.enc1 = _conv(3, w)
        self.enc2 = _conv(w, 2 * w, 2)
        self.enc3 = nn.Sequential(_conv(2 * w, 4 * w, 2), _conv(4 * w, 4 * w))
        self.enc4 = nn.Sequential(_conv(4 * w, 4 * w, 2), _conv(4 * w, 4 * w))
        # 1x1 fusions after each skip: the 3x3 work stays at low resolution.
        self.dec3 = _fuse(8 * w, 4 * w)
        self.dec2 = _fuse(6 * w, 2 * w)
        self.dec1 = _fuse(3 * w, w)
        self.head = nn.Conv2d(w, 1, 3, 1, 1)

    @staticmethod
    def _up_cat(x: Tensor, skip: Tensor) -> Tensor:
        return torch.cat([F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False), skip], dim=1)

    def logits(self, x: Tensor) -> Tensor:
        f1 = self.enc1(x)
        f2 = self.enc2(f1)
        f3 = self.enc3(f2)
        f4 = self.enc4(f3)
        d3 = self.dec3(self._up_cat(f4, f3))
        d2 = self.dec2(self._up_cat(d3, f2))
        return self.head(self.dec1(self._up_cat(d2, f1)))
