"""DeDoDe-L through kornia (architecture and weight names are kornia's; nothing re-implemented)."""

from __future__ import annotations

import torch
from kornia.feature.dedode.dedode import urls as kornia_dedode_urls
from kornia.feature.dedode.dedode_models import get_detector
from torch import Tensor, nn

from .base import IMAGENET_MEAN, IMAGENET_STD, Detector
from .registry import register_detector

__all__ = ["DeDoDeL"]

_AMP = {"float16": torch.float16, "bfloat16": torch.bfloat16, "float32": torch.float32}


@register_detector("dedode_l")
class DeDoDeL(Detector):
    """kornia's DeDoDe-L detector (VGG19-BN encoder, 4-scale refiner decoder); its output is a logit map.

    Input is ImageNet-normalised and zero-padded to a multiple of 8 (the VGG stride), then cropped back. Weight
    names are kornia's (``L-upright`` is the paper's, also ``L-C4``, ``L-SO2``, ``L-C4-v2``); a local
    ``dedode_detector_L.pth`` in the official key layout loads too. The state dict of :meth:`weights_target` is the
    official layout, so an exported student loads straight into ``kornia.feature.DeDoDe().detector``.

    Args:
        amp_dtype: kornia's internal CUDA autocast dtype (no effect on CPU).
    """

    size_multiple = 8
    named_weights = {name: list(srcs) for name, srcs in kornia_dedode_urls["detector"].items()}

    def __init__(self, amp_dtype: str = "float16"):
        super().__init__(mean=IMAGENET_MEAN, std=IMAGENET_STD)
        if amp_dtype not in _AMP:
            raise ValueError(f"amp_dtype must be one of {sorted(_AMP)}, got {amp_dtype!r}")
        self.net = get_detector("L", _AMP[amp_dtype])

    def weights_target(self) -> nn.Module:
        """kornia's ``DeDoDeDetector`` (the official key layout)."""
        return self.net

    def logits(self, x: Tensor) -> Tensor:
        return self.net(x)
