"""A small shared-backbone detector (one encoder, a keypoint head and a descriptor head) that trains on a CPU."""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor, nn

from .base import Detector
from .registry import register_detector
from .tiny import TinyCNN, _conv, _fuse
from .weights import load_detector_weights

__all__ = ["TinySharedCNN", "sample_descriptor_grid"]

STRIDES = (1, 2, 4)  # descriptor_stride: a level of the encoder


def sample_descriptor_grid(descriptors: Tensor, keypoints: Tensor, stride: int) -> Tensor:
    """Bilinear samples of a dense descriptor map at image pixels, L2-normalised.

    Cell ``(i, j)`` of a map at ``1/stride`` is the block of pixels ``[s*j, s*(j+1)) x [s*i, s*(i+1))`` and sits
    at its centre, ``(s*j + (s-1)/2, s*i + (s-1)/2)`` (``align_corners=False``: average pooling's grid), so pixel
    ``x`` is read at cell coordinate ``(x + 0.5) / s - 0.5``; outside the map the border cell is repeated.

    Args:
        descriptors: ``(B,D,h,w)``, the grid of the padded batch (padding at the bottom/right).
        keypoints: ``(B,K,2)`` ``(x, y)`` image pixels (pixel centres at integers).
        stride: image pixels per cell side.

    Returns:
        ``(B,K,D)`` float32, unit length, differentiable with respect to ``descriptors``.
    """
    h, w = descriptors.shape[-2:]
    size = keypoints.new_tensor([w * stride, h * stride], dtype=descriptors.dtype)
    grid = (keypoints.to(descriptors.dtype) + 0.5) / size * 2 - 1  # (B,K,2) in grid_sample's [-1, 1]
    sampled = F.grid_sample(descriptors, grid[:, :, None], mode="bilinear", padding_mode="border", align_corners=False)
    return F.normalize(sampled[..., 0].transpose(1, 2).float(), dim=-1)


class _Decoder(nn.Module):
    """Upsample-and-fuse from the encoder's 1/8 features up to level ``finest`` (1 = full resolution, 3 = 1/4)."""

    def __init__(self, width: int, finest: int):
        super().__init__()
        w = width
        # the same 1x1 fusions as TinyCNN's decoder, stopping at the finest level the head needs
        fusions = {3: _fuse(8 * w, 4 * w), 2: _fuse(6 * w, 2 * w), 1: _fuse(3 * w, w)}
        self.levels = [lvl for lvl in (3, 2, 1) if lvl >= finest]
        self.fuse = nn.ModuleList(fusions[lvl] for lvl in self.levels)

    def forward(self, feats: list[Tensor]) -> Tensor:
        d = feats[3]
        for lvl, fuse in zip(self.levels, self.fuse):
            d = fuse(TinyCNN._up_cat(d, feats[lvl - 1]))
        return d


@register_detector("tiny_shared")
class TinySharedCNN(Detector):
    """TinyCNN's four-scale encoder shared by a keypoint head and a descriptor head (SuperPoint's layout).

    - encoder (shared): TinyCNN's, features at 1, 1/2, 1/4 and 1/8 resolution (``w``, ``2w``, ``4w``, ``4w``
      channels);
    - keypoint head: TinyCNN's decoder (1x1 fusions of the upsampled coarse features with each skip, up to full
      resolution) and a 3x3 convolution to the logits ``(B,1,H,W)``;
    - descriptor head: its own decoder up to ``1/descriptor_stride``, a 3x3 convolution and a 1x1 projection to
      ``descriptor_dim`` channels.

    :meth:`forward` runs the encoder and the keypoint head only; :meth:`dense` runs both heads on one encoder pass.
    :meth:`describe` samples the map bilinearly (:func:`sample_descriptor_grid`) and L2-normalises.
    :meth:`detection_parameters` is the keypoint head, so ``student.trainable=detection_head`` keeps the encoder and
    the descriptors bit-identical. ``width=16, descriptor_dim=128, descriptor_stride=2`` has 184,833 parameters.

    Args:
        width: channels at full resolution (doubled at 1/2, quadrupled below).
        descriptor_dim: ``D`` of the descriptors.
        descriptor_stride: 1, 2 or 4: the resolution of the descriptor map (``1/stride``).
        trunk_weights: TinyCNN weights of the same ``width`` (a name such as ``demo-teacher``, or a file) to start the
            encoder and the keypoint head from (their layers are TinyCNN's); the descriptor head keeps its random
            initialisation. ``None``: all random.
    """

    size_multiple = 8
    named_weights = {
        # Keypoints fitted to the Hessian teacher, descriptors to dense SIFT, on the synthetic scenes
        # (`semavoid +recipe=fit_demo_shared_teacher`).
        "demo-shared-teacher": ["package:semavoid/assets/demo_shared_teacher.pt"],
    }

    def __init__(
        self, width: int = 16, descriptor_dim: int = 128, descriptor_stride: int = 2, trunk_weights: str | None = None
    ):
        super().__init__(mean=(0.5, 0.5, 0.5), std=(0.25, 0.25, 0.25))
        if int(descriptor_stride) not in STRIDES or int(descriptor_dim) < 1:
            raise ValueError(f"descriptor_stride must be one of {STRIDES} and descriptor_dim >= 1")
        w = int(width)
        self.width, self.descriptor_dim, self.descriptor_stride = w, int(descriptor_dim), int(descriptor_stride)
        self.enc1 = _conv(3, w)
        self.enc2 = _conv(w, 2 * w, 2)
        self.enc3 = nn.Sequential(_conv(2 * w, 4 * w, 2), _conv(4 * w, 4 * w))
        self.enc4 = nn.Sequential(_conv(4 * w, 4 * w, 2), _conv(4 * w, 4 * w))
        self.keypoint_decoder = _Decoder(w, 1)
        self.keypoint_out = nn.Conv2d(w, 1, 3, 1, 1)
        level = {1: 1, 2: 2, 4: 3}[self.descriptor_stride]
        c = {1: w, 2: 2 * w, 3: 4 * w}[level]
        self.descriptor_decoder = _Decoder(w, level)
        self.descriptor_out = nn.Sequential(_conv(c, 2 * c), nn.Conv2d(2 * c, self.descriptor_dim, 1))
        if trunk_weights is not None:
            self._load_trunk(str(trunk_weights))

    def _load_trunk(self, weights: str) -> None:
        """The encoder and the keypoint head from TinyCNN weights of the same width (their layers are TinyCNN's)."""
        tiny = TinyCNN(self.width)
        load_detector_weights(tiny, weights)
        rename = {"dec3.": "keypoint_decoder.fuse.0.", "dec2.": "keypoint_decoder.fuse.1.",
                  "dec1.": "keypoint_decoder.fuse.2.", "head.": "keypoint_out."}  # fmt: skip
        state = {}
        for key, value in tiny.state_dict().items():
            old = next((o for o in rename if key.startswith(o)), None)
            state[rename[old] + key.removeprefix(old) if old else key] = value
        missing, unexpected = self.load_state_dict(state, strict=False)
        if unexpected or any(not k.startswith(("descriptor_decoder.", "descriptor_out.")) for k in missing):
            raise RuntimeError(f"TinyCNN weights do not map onto tiny_shared: {unexpected or missing}")

    def _encode(self, x: Tensor) -> list[Tensor]:
        f1 = self.enc1(x)
        f2 = self.enc2(f1)
        f3 = self.enc3(f2)
        return [f1, f2, f3, self.enc4(f3)]

    def logits(self, x: Tensor) -> Tensor:
        return self.keypoint_out(self.keypoint_decoder(self._encode(x)))

    def dense_maps(self, x: Tensor) -> tuple[Tensor, Tensor]:
        feats = self._encode(x)
        logits = self.keypoint_out(self.keypoint_decoder(feats))
        return logits, self.descriptor_out(self.descriptor_decoder(feats))

    def describe(self, descriptors: Tensor, keypoints: Tensor) -> Tensor:
        return sample_descriptor_grid(descriptors, keypoints, self.descriptor_stride)

    def unused_parameters(self, dense: bool = False) -> list[str]:
        """The descriptor head when only the keypoint map is used (``dense=False``)."""
        heads = () if dense else ("descriptor_decoder", "descriptor_out")
        return [f"{h}.{n}" for h in heads for n, _ in getattr(self, h).named_parameters()]

    def detection_parameters(self) -> dict[str, slice | None]:
        heads = ("keypoint_decoder", "keypoint_out")
        return {f"{h}.{n}": None for h in heads for n, _ in getattr(self, h).named_parameters()}
