"""Weightless teachers built on kornia's corner/blob responses."""

from __future__ import annotations

from typing import Literal

import kornia
import torch
from torch import Tensor

from .base import Detector
from .registry import register_detector

__all__ = ["ClassicalDetector", "response_to_logits"]

Response = Literal["hessian", "harris", "gftt", "dog"]


def response_to_logits(response: Tensor, sharpness: float = 1.0, eps: float = 1e-6) -> Tensor:
    """Turn a non-negative score map into logits: ``sharpness * log(r / max(r) + eps)``.

    The spatial softmax of the result is proportional to ``(r / max r + eps) ** sharpness``: with ``sharpness=1`` a
    pixel's keypoint probability is proportional to its response. ``eps`` bounds the logits below at
    ``sharpness * log(eps)`` so flat regions keep a finite, tiny probability. This is the documented conversion for
    any detector whose map is not a logit map (ReLU maps, sigmoid maps, classical responses).

    Args:
        response: ``(B,1,H,W)`` with values >= 0.
        sharpness: exponent of the response in the distribution.
        eps: floor relative to the per-image maximum.

    Returns:
        ``(B,1,H,W)`` float32 logits, at most ``sharpness * log(1 + eps)``.
    """
    r = response.float().clamp_min(0)
    peak = r.flatten(1).amax(dim=1).clamp_min(torch.finfo(torch.float32).tiny).view(-1, 1, 1, 1)
    return sharpness * torch.log(r / peak + eps)


@register_detector("classical")
class ClassicalDetector(Detector):
    """A classical detector on the grey image: |det Hessian|, Harris, GFTT or |DoG|.

    Args:
        response: which kornia response.
        sigma: Gaussian blur applied to the grey image first (pixels; 0 for none).
        sharpness: see :func:`response_to_logits`.
        eps: see :func:`response_to_logits`.
    """

    def __init__(self, response: Response = "hessian", sigma: float = 1.0, sharpness: float = 1.0, eps: float = 1e-6):
        super().__init__()
        if response not in ("hessian", "harris", "gftt", "dog"):
            raise ValueError(f"unknown response {response!r}; choose hessian, harris, gftt or dog")
        self.response, self.sigma, self.sharpness, self.eps = response, float(sigma), float(sharpness), float(eps)

    def _blur(self, x: Tensor, sigma: float) -> Tensor:
        if sigma <= 0:
            return x
        k = 2 * int(3 * sigma + 0.5) + 1
        return kornia.filters.gaussian_blur2d(x, (k, k), (sigma, sigma), border_type="reflect")

    def logits(self, x: Tensor) -> Tensor:
        grey = self._blur(kornia.color.rgb_to_grayscale(x.float()), self.sigma)
        if self.response == "hessian":
            r = kornia.feature.hessian_response(grey).abs()
        elif self.response == "harris":
            r = kornia.feature.harris_response(grey)
        elif self.response == "gftt":
            r = kornia.feature.gftt_response(grey)
        else:
            s = max(self.sigma, 0.5)
            r = (self._blur(grey, 1.6 * s) - grey).abs()
        return response_to_logits(r, self.sharpness, self.eps)
