"""Descriptors for semavoid's dense detectors: DeDoDe-B/G through kornia (weights needed), SIFT at the detector's
keypoints (no weights), the detector's own (DISK, ALIKED, XFeat), or none (detection-only benchmarks such as
avoidance)."""

from __future__ import annotations

import inspect
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import torch
import torch.nn.functional as F
from kornia.feature.dedode.dedode import urls as kornia_dedode_urls
from kornia.feature.dedode.dedode_models import get_descriptor
from torch import nn

from ..detectors.base import IMAGENET_MEAN, IMAGENET_STD, Detector
from ..detectors.dedode import DeDoDeL
from ..detectors.registry import DETECTORS
from ..detectors.weights import load_detector_weights
from ..errors import ConfigError
from ..identity import Identified
from ..io.weights import state_sha1
from ..masks.base import pixel_of
from ..registry import Registry
from .opencv import sift_descriptors

__all__ = [
    "Descriptor",
    "DeDoDeDescriptor",
    "SiftDescriptor",
    "PatchDescriptor",
    "NoDescriptor",
    "OwnDescriptor",
    "DESCRIPTORS",
    "build_descriptor",
]

# the DeDoDe networks see one preprocessing, kornia's: the detector's pad multiple is the descriptor's too
_DEDODE_MULTIPLE = DeDoDeL.size_multiple


class Descriptor(Identified, ABC):
    """``describe(image (H,W,3) uint8, keypoints (N,2) xy) -> ((D,N) float32 L2-comparable, kept bool (N,))``.

    ``kept`` is False for keypoints the descriptor could not describe (they are dropped, never given a dummy
    descriptor that would match other dummies). :meth:`identity` is derived from the constructor's arguments.
    """

    dim: int

    @abstractmethod
    def describe(self, image: np.ndarray, keypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


class NoDescriptor(Descriptor):
    """No descriptor (``D = 0``): detection-only evaluations."""

    dim = 0

    def describe(self, image: np.ndarray, keypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros((0, len(keypoints)), np.float32), np.ones(len(keypoints), bool)


class SiftDescriptor(Descriptor):
    """Upright SIFT at the detector's keypoints, one fixed support size (weight-free; for the demo models).

    Args:
        size: support diameter in pixels.
    """

    dim = 128

    def __init__(self, size: float = 12.0):
        self.size = float(size)

    def describe(self, image: np.ndarray, keypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return sift_descriptors(image, keypoints, self.size)


class PatchDescriptor(Descriptor):
    """The raw RGB patch around each keypoint (``3 * size**2`` values in [0,1]): a deliberately leaky descriptor,
    the worst case for privacy audits (what an attacker recovers from it bounds what any descriptor leaks).

    Args:
        size: odd patch side in pixels.
    """

    def __init__(self, size: int = 5):
        if size < 1 or size % 2 == 0:
            raise ConfigError(f"patch size must be odd and >= 1, got {size}")
        self.size = int(size)
        self.dim = 3 * self.size**2

    def describe(self, image: np.ndarray, keypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r = self.size // 2
        padded = np.pad(image.astype(np.float32) / 255, ((r, r), (r, r), (0, 0)), mode="edge")
        h, w = image.shape[:2]
        x, y = pixel_of(keypoints, h, w)
        dy, dx = np.mgrid[0 : self.size, 0 : self.size]
        patches = padded[y[:, None, None] + dy, x[:, None, None] + dx]  # (N, s, s, 3)
        return np.ascontiguousarray(patches.reshape(len(x), -1).T), np.ones(len(x), bool)


class _DeDoDeNet(nn.Module):
    """Holds kornia's descriptor network so its state dict has the official key layout."""

    named_weights: ClassVar[dict[str, list[str]]] = {k: list(v) for k, v in kornia_dedode_urls["descriptor"].items()}

    def __init__(self, kind: str):
        super().__init__()
        self.net = get_descriptor(kind, torch.float16)

    def weights_target(self) -> nn.Module:
        return self.net


class DeDoDeDescriptor(Descriptor):
    """DeDoDe-B (VGG19) or DeDoDe-G (DINOv2 + VGG) dense descriptors sampled bilinearly at the keypoints.

    Args:
        weights: a kornia weight name (``B-upright``, ``G-upright``, ``B-C4`` ...; the kind is its first letter) or a
            local ``dedode_descriptor_{B,G}.pth``; then ``kind`` says which.
        kind: ``"B"`` or ``"G"``; inferred from a weight name.
        device: where the network runs.
    """

    def __init__(self, weights: str = "B-upright", kind: str | None = None, device: str = "cpu"):
        kind = kind or (weights[0] if weights in _DeDoDeNet.named_weights else None)
        if kind not in ("B", "G"):
            raise ConfigError(f"DeDoDe descriptor kind must be 'B' or 'G' (set descriptor.kind), got {kind!r}")
        self.kind, self.weights, self.device = kind, weights, torch.device(device)
        self.model = _DeDoDeNet(kind)
        load_detector_weights(self.model, weights)
        self.model.eval().to(self.device)
        self.dim = 256

    @torch.no_grad()
    def describe(self, image: np.ndarray, keypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h, w = image.shape[:2]
        x = torch.from_numpy(image).to(self.device).permute(2, 0, 1)[None].float() / 255
        mean = torch.tensor(IMAGENET_MEAN, device=self.device).view(1, 3, 1, 1)
        std = torch.tensor(IMAGENET_STD, device=self.device).view(1, 3, 1, 1)
        x = (x - mean) / std
        # kornia's DeDoDe.describe pads B and G alike (to G's DINOv2 patch, 14) after normalising: the pad is the mean
        x = F.pad(x, (0, (-w) % _DEDODE_MULTIPLE, 0, (-h) % _DEDODE_MULTIPLE))
        dense = self.model.net(x)[..., :h, :w].float()
        kp = torch.from_numpy(np.asarray(keypoints, np.float32)).to(self.device)
        # pixel centres at integers -> grid_sample's [-1, 1] with align_corners=False
        grid = torch.stack([(kp[:, 0] + 0.5) / w, (kp[:, 1] + 0.5) / h], -1) * 2 - 1
        d = F.grid_sample(dense, grid[None, None], mode="bilinear", align_corners=False)[0, :, 0]
        self.dim = d.shape[0]
        return F.normalize(d, dim=0).cpu().numpy(), np.ones(len(keypoints), bool)

    def identity_value(self, name: str, value: Any) -> Any:
        return self.kind if name == "kind" else super().identity_value(name, value)  # as inferred from a weight name

    def identity_extra(self) -> dict[str, Any]:
        return {"sha1": state_sha1(self.model)}


class OwnDescriptor(Descriptor):
    """The detector's own descriptors (DISK, ALIKED, XFeat): its dense map from the same network pass as the
    keypoints, sampled at them by :meth:`Detector.describe` (kornia's sampling for that model).

    :class:`~semavoid.features.dense.DetectorFeatures` binds it to its detector and calls :meth:`describe_dense`;
    it has no meaning without a detector (``describe`` on an image refuses).
    """

    def __init__(self) -> None:
        self.dim = 0
        self._owner = ""

    def bind(self, detector: Detector) -> None:
        """Use ``detector``'s descriptors; ConfigError if it has none."""
        if detector.descriptor_dim <= 0:
            raise ConfigError(
                f"descriptor=own: {type(detector).__name__} has no descriptors of its own (detectors with one: "
                f"{', '.join(sorted(n for n, c in DETECTORS.items() if c.descriptor_dim > 0))}); "
                "choose another descriptor (sift, dedode, ...)"
            )
        self.detector, self.dim, self._owner = detector, int(detector.descriptor_dim), type(detector).__qualname__

    def describe(self, image: np.ndarray, keypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise ConfigError("descriptor=own samples a detector's dense descriptors: use it with a detector")

    def describe_dense(self, descriptors: torch.Tensor, keypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``descriptors`` ``(D,h,w)`` of one image (from ``Detector.dense``) at ``keypoints`` ``(N,2)`` xy ->
        ``((D,N) float32, kept (N,) all True)``."""
        kp = torch.from_numpy(np.asarray(keypoints, np.float32)).to(descriptors.device)[None]
        d = self.detector.describe(descriptors[None], kp)[0]  # (N, D)
        return np.ascontiguousarray(d.T.cpu().numpy(), np.float32), np.ones(len(keypoints), bool)

    def identity_extra(self) -> dict[str, Any]:
        return {"detector": self._owner}  # the weights are in the feature method's identity


# entry-point group ``semavoid.descriptors``
DESCRIPTORS: Registry[type[Descriptor]] = Registry("descriptor", Descriptor)
for _name, _cls in [
    ("none", NoDescriptor), ("sift", SiftDescriptor), ("dedode", DeDoDeDescriptor), ("patch", PatchDescriptor),
    ("own", OwnDescriptor),
]:  # fmt: skip
    DESCRIPTORS.add(_name, _cls)


def build_descriptor(spec: Mapping[str, Any] | None, device: str = "cpu") -> Descriptor:
    """``{name: none|sift|dedode|patch|own, **options}``; ``None`` means no descriptor. ``device`` is the default for
    descriptors that run a network."""
    if spec is None:
        return NoDescriptor()
    spec = dict(spec)
    if "device" in inspect.signature(DESCRIPTORS.resolve(spec)[0]).parameters:
        spec.setdefault("device", device)
    return DESCRIPTORS.build(spec)
