"""The inversion attack's optional perceptual loss: distances between VGG16 activations (as InvSfM's L1 +
perceptual objective), built here in torchvision's layer layout so its ImageNet weights load without torchvision."""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..errors import ConfigError, DataError
from .config import VGG16_URL

__all__ = ["VGG16_URL", "VGG16Features", "PerceptualLoss"]

_CFG = (64, 64, "M", 128, 128, "M", 256, 256, 256, "M", 512, 512, 512, "M", 512, 512, 512)
LAYERS = {"relu1_2": 3, "relu2_2": 8, "relu3_3": 15, "relu4_3": 22, "relu5_3": 29}  # indices in vgg16.features
_MEAN, _STD = (0.485, 0.456, 0.406), (0.229, 0.224, 0.225)


class VGG16Features(nn.Module):
    """VGG16's convolutional layers up to the deepest requested tap, indexed as torchvision's ``vgg16().features``.

    Args:
        layers: taps among ``relu1_2, relu2_2, relu3_3, relu4_3, relu5_3``.
    """

    def __init__(self, layers: Sequence[str] = ("relu1_2", "relu2_2", "relu3_3")):
        super().__init__()
        unknown = [k for k in layers if k not in LAYERS]
        if unknown or not layers:
            raise ConfigError(f"unknown VGG16 layer(s) {unknown or list(layers)}; valid: {list(LAYERS)}")
        self.taps = sorted(LAYERS[k] for k in layers)
        mods: list[nn.Module] = []
        cin = 3
        for v in _CFG:
            if v == "M":
                mods.append(nn.MaxPool2d(2, 2))
            else:
                mods += [nn.Conv2d(cin, int(v), 3, padding=1), nn.ReLU(inplace=False)]
                cin = int(v)
            if len(mods) > self.taps[-1]:
                break
        self.features = nn.Sequential(*mods[: self.taps[-1] + 1])
        self.register_buffer("mean", torch.tensor(_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(_STD).view(1, 3, 1, 1), persistent=False)

    def load_torchvision(self, state: dict[str, Tensor], origin: str) -> None:
        """Load the ``features.*`` tensors of a torchvision VGG16 state dict (the classifier is ignored)."""
        own = self.state_dict()
        missing = [k for k in own if k not in state]
        if missing:
            raise DataError(f"{origin} is not a torchvision VGG16 state dict (no {missing[0]})")
        try:
            self.load_state_dict({k: state[k] for k in own}, strict=True)
        except RuntimeError as exc:
            raise DataError(f"{origin} does not fit VGG16: {str(exc)[:300]}") from None

    def forward(self, x: Tensor) -> list[Tensor]:
        """``(B,3,H,W)`` RGB in [0,1] -> the activations at each tap."""
        x = (x - self.mean) / self.std
        out = []
        for i, layer in enumerate(self.features):
            x = layer(x)
            if i in self.taps:
                out.append(x)
        return out


class PerceptualLoss(nn.Module):
    """Mean L1 distance between VGG16 activations of two images; the network is frozen.

    Args:
        weights: a torchvision VGG16 state-dict file or URL (default: torchvision's ImageNet weights, fetched through
            the torch hub cache; offline, the error says where to put the file).
        layers: the taps.
    """

    def __init__(self, weights: str = VGG16_URL, layers: Sequence[str] = ("relu1_2", "relu2_2", "relu3_3")):
        super().__init__()
        from ..io.weights import read_weights

        self.vgg = VGG16Features(layers)
        self.vgg.load_torchvision(read_weights(weights, "vgg16 (perceptual loss)"), str(weights))
        self.vgg.eval().requires_grad_(False)

    def forward(self, pred: Tensor, target: Tensor) -> Tensor:
        """Scalar loss of ``pred`` against ``target`` (both ``(B,3,H,W)`` in [0,1])."""
        with torch.no_grad():
            ref = self.vgg(target)
        feats = self.vgg(pred)
        return sum(F.l1_loss(a, b) for a, b in zip(feats, ref)) / len(feats)
