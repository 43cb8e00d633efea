"""ALIKED through kornia (``kornia.feature.ALIKED``: architectures and weight names are kornia's)."""

from __future__ import annotations

import contextlib
from typing import Any

import torch
import torch.nn.functional as F
from kornia.feature import ALIKED
from kornia.feature.aliked.aliked import _ALIKED_CFGS, _CHECKPOINT_URLS, InputPadder
from torch import Tensor, nn

from ..errors import ConfigError
from .base import Detector
from .classical import response_to_logits
from .registry import register_detector

__all__ = ["ALIKEDDetector", "ALIKED_MODELS"]

ALIKED_MODELS: tuple[str, ...] = tuple(_ALIKED_CFGS)  # kornia's model names, which are also its weight names


@register_detector("aliked")
class ALIKEDDetector(Detector):
    """kornia's ALIKED: a multi-scale backbone, a score head (sigmoid map) and the SDDH deformable descriptor head.

    The score map ``s`` is a sigmoid in (0, 1), converted once with :func:`response_to_logits`
    (``sharpness * log(s / max s + eps)``), so the spatial softmax is proportional to the score kornia ranks
    keypoints by. The image goes in as RGB in [0, 1] without normalisation, and kornia's own padding is used (the
    image is replicate-padded around its centre to a multiple of 32 and the maps are cropped back), so the maps are
    kornia's at every size. Weight names are kornia's model names (``aliked-n16``, ``aliked-n16rot``,
    ``aliked-n32``, ``aliked-t16``); a weight name sets ``model_name`` when the config leaves it out. A local file in
    the layout of ``kornia.feature.ALIKED`` loads too, and :meth:`weights_target` is that module.

    Descriptors: ``dense`` returns the feature map ``(B,D,H,W)`` (``D`` = 128, 64 for ``aliked-t16``) before kornia's
    L2 normalisation; :meth:`describe` normalises it and runs kornia's SDDH head on it at the keypoints (deformable
    sampling positions predicted from the 3x3 patch around each keypoint, then aggregation and L2 normalisation), as
    ``ALIKED.forward`` does. The score head is the only detection module (:meth:`detection_parameters`).

    Args:
        model_name: one of :data:`ALIKED_MODELS`.
        sharpness, eps: see :func:`response_to_logits`.
    """

    named_weights = {name: [url.format(name) for url in _CHECKPOINT_URLS] for name in ALIKED_MODELS}
    descriptor_dim = 128  # aliked-n16; each instance sets its model's

    def __init__(self, model_name: str = "aliked-n16", sharpness: float = 1.0, eps: float = 1e-6) -> None:
        super().__init__()
        if model_name not in _ALIKED_CFGS:
            raise ConfigError(f"unknown ALIKED model_name {model_name!r}; kornia has {', '.join(ALIKED_MODELS)}")
        self.model_name, self.sharpness, self.eps = model_name, float(sharpness), float(eps)
        # On the meta device (semavoid's layout probe) kornia's DKD grid (torch.linspace) first loads torch's
        # decompositions, seconds of start-up; the network is small (<1M parameters), so it is built on the CPU there.
        with torch.device("cpu") if torch.get_default_device().type == "meta" else contextlib.nullcontext():
            self.net = ALIKED(model_name)
        self.descriptor_dim = int(_ALIKED_CFGS[model_name][4])

    @classmethod
    def options_for_weights(cls, weights: str) -> dict[str, Any]:
        return {"model_name": weights} if weights in _ALIKED_CFGS else {}

    def weights_target(self) -> nn.Module:
        """kornia's ``ALIKED`` (the official key layout)."""
        return self.net

    def dense_maps(self, x: Tensor) -> tuple[Tensor, Tensor]:
        # The map before kornia's L2 normalisation (the input of its score head, cropped as kornia crops): a loss on
        # a few of its cells then normalises only those, and its backward skips a pass over the whole map.
        features: list[Tensor] = []
        hook = self.net.score_head.register_forward_pre_hook(lambda _, args: features.append(args[0]))
        try:
            _, score_map = self.net.extract_dense_map(x)
        finally:
            hook.remove()
        unnormalised = InputPadder(x.shape[-2], x.shape[-1], 32).unpad(features[0])
        return response_to_logits(score_map, self.sharpness, self.eps), unnormalised

    def logits(self, x: Tensor) -> Tensor:
        return self.dense_maps(x)[0]

    def describe(self, descriptors: Tensor, keypoints: Tensor) -> Tensor:
        b, _, h, w = descriptors.shape
        if keypoints.shape[1] == 0:
            return descriptors.new_zeros(b, 0, self.descriptor_dim, dtype=torch.float32)
        # ALIKED's keypoints are (x, y) / (w - 1, h - 1) mapped to [-1, 1] (align_corners=True), as DKD gives them
        wh = torch.tensor([w - 1, h - 1], device=keypoints.device, dtype=torch.float32)
        normalised = keypoints.float() / wh * 2 - 1
        feature_map = F.normalize(descriptors, p=2, dim=1)  # as extract_dense_map normalises it
        descs, _ = self.net.desc_head(feature_map, list(normalised.to(descriptors.dtype)))
        return torch.stack(descs).float()

    def detection_parameters(self) -> dict[str, slice | None]:
        return {f"net.score_head.{name}": None for name, _ in self.net.score_head.named_parameters()}

    def unused_parameters(self, dense: bool = False) -> list[str]:
        # the SDDH head samples at keypoints (describe); the dense maps come from the backbone alone
        return [f"net.desc_head.{name}" for name, _ in self.net.desc_head.named_parameters()]
