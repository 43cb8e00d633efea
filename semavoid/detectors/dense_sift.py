"""A weightless teacher with descriptors: a classical keypoint response and kornia's dense SIFT."""

from __future__ import annotations

import kornia
import torch.nn.functional as F
from kornia.feature import DenseSIFTDescriptor
from torch import Tensor

from .classical import ClassicalDetector, Response
from .registry import register_detector
from .tiny_shared import STRIDES, sample_descriptor_grid

__all__ = ["DenseSIFTDetector"]

# DenseSIFTDescriptor's 4x4 bins of 4 px: with this padding its stride-1 map has H+1 rows, row i centred at i - 1/2
_PAD = 6


@register_detector("classical_sift")
class DenseSIFTDetector(ClassicalDetector):
    """:class:`ClassicalDetector`'s keypoint logits and upright RootSIFT descriptors at every pixel (no weights).

    The descriptors are kornia's :class:`~kornia.feature.DenseSIFTDescriptor` (8 orientations, 4x4 spatial bins of
    4 px: a 16 px support, RootSIFT) on the grey image, computed at the centre of every cell of the
    ``1/descriptor_stride`` grid of :func:`~semavoid.detectors.tiny_shared.sample_descriptor_grid` (the grid of a
    ``tiny_shared`` student with the same stride; at stride 1, the mean of two half-pixel neighbours).
    ``size_multiple`` is 8, a ``tiny_shared`` student's, so both pad a batch alike and their grids agree. The
    shipped ``demo-shared-teacher`` was fitted to it (``+recipe=fit_demo_shared_teacher``).

    Args:
        response, sigma, sharpness, eps: the keypoint map, see :class:`ClassicalDetector`.
        descriptor_stride: 1, 2 or 4 (``1/stride`` resolution of the descriptor map).
    """

    size_multiple = 8
    descriptor_dim = 128

    def __init__(
        self,
        response: Response = "hessian",
        sigma: float = 1.0,
        sharpness: float = 1.0,
        eps: float = 1e-6,
        descriptor_stride: int = 2,
    ):
        super().__init__(response, sigma, sharpness, eps)
        if int(descriptor_stride) not in STRIDES:
            raise ValueError(f"descriptor_stride must be one of {STRIDES}, got {descriptor_stride}")
        self.descriptor_stride = int(descriptor_stride)
        self.sift = DenseSIFTDescriptor(padding=_PAD, stride=self.descriptor_stride)

    def dense_maps(self, x: Tensor) -> tuple[Tensor, Tensor]:
        grey = kornia.color.rgb_to_grayscale(x.float())
        s = self.descriptor_stride
        if s == 1:  # the mean of the two half-pixel neighbours sits on the pixel
            return self.logits(x), F.avg_pool2d(self.sift(grey), 2, stride=1)
        # row i of the stride-s map is centred at s*i - 1/2 of its input: cropping s/2 rows puts it on the cell centre
        return self.logits(x), self.sift(grey[..., s // 2 :, s // 2 :])

    def describe(self, descriptors: Tensor, keypoints: Tensor) -> Tensor:
        return sample_descriptor_grid(descriptors, keypoints, self.descriptor_stride)
