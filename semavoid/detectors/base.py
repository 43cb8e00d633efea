"""The detector protocol: RGB images in [0, 1] -> dense keypoint logits at input resolution."""

from __future__ import annotations

from abc import abstractmethod
from typing import Any, ClassVar

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..identity import Identified
from ..keypoints import select_keypoints

__all__ = ["Detector", "IMAGENET_MEAN", "IMAGENET_STD"]

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class Detector(Identified, nn.Module):
    """Base class of every detector in semavoid.

    ``forward(images (B,3,H,W) float in [0,1]) -> logits (B,1,H,W) float32`` at the input resolution. The
    spatial softmax of the logits is the detector's keypoint distribution. A subclass implements
    :meth:`logits` on an already normalised and padded batch; this class normalises (``mean``/``std``, ``None``
    for none), zero-pads the normalised image at the bottom/right to a multiple of ``size_multiple`` (so the pad is
    the mean colour) and crops the map back. Images are never resized.

    A detector with descriptors of its own (``descriptor_dim > 0``) also implements :meth:`dense_maps` (keypoint
    logits and dense descriptors from one network pass) and :meth:`describe` (its own way of sampling them at
    keypoints); :meth:`dense` is the public one-pass call. :meth:`detection_parameters` names the parameters that
    make the keypoint map and nothing else (see :func:`semavoid.detectors.train_detection_only`).
    :meth:`identity` is derived from the constructor's arguments (:class:`~semavoid.identity.Identified`); the
    weights are not part of it (a feature method adds their digest).

    Class attributes a subclass may set:
        size_multiple: what the padded size is a multiple of: the network's stride, or the multiple its upstream
            implementation pads to (14 for DeDoDe-L, as kornia's ``DeDoDe``).
        named_weights: weight names this detector knows (``name -> URL or packaged file``), see
            :func:`semavoid.detectors.load_detector_weights`.
        descriptor_dim: ``D`` of its own descriptors, 0 for a detection-only network.

    Example:
        >>> import torch
        >>> from semavoid import Detector
        >>> class Brightness(Detector):
        ...     '''A toy detector: keypoints where the image is bright.'''
        ...     def logits(self, x):  # x: (B,3,H,W), normalised and padded
        ...         return 10 * x.mean(1, keepdim=True)
        >>> det = Brightness().eval()
        >>> images = torch.zeros(1, 3, 16, 24)
        >>> images[0, :, 4, 5] = 1.0  # one bright pixel at x=5, y=4
        >>> det(images).shape  # logits (B,1,H,W) at the input resolution
        torch.Size([1, 1, 16, 24])
        >>> keypoints, scores = det.detect(images, 1)
        >>> keypoints  # (B,K,2) x, y pixels
        tensor([[[5., 4.]]])
    """

    size_multiple: ClassVar[int] = 1
    named_weights: ClassVar[dict[str, list[str]]] = {}
    descriptor_dim: int = 0  # a class attribute, or set per instance when it depends on the options (ALIKED)

    def __init__(self, mean: tuple[float, float, float] | None = None, std: tuple[float, float, float] | None = None):
        super().__init__()
        if (mean is None) != (std is None):
            raise ValueError("give both mean and std, or neither")
        if mean is not None:
            self.register_buffer("_mean", torch.tensor(mean).view(1, 3, 1, 1), persistent=False)
            self.register_buffer("_std", torch.tensor(std).view(1, 3, 1, 1), persistent=False)
        else:
            self._mean = None
            self._std = None

    @abstractmethod
    def logits(self, x: Tensor) -> Tensor:
        """Logits ``(B,1,H',W')`` of a normalised, padded batch ``(B,3,H',W')``."""

    @classmethod
    def options_for_weights(cls, weights: str) -> dict[str, Any]:
        """Constructor options a weight name implies (e.g. ALIKED's ``model_name``); options a config gives win."""
        return {}

    def _restore_shared_rows(self) -> None:
        """Write the kept values back into rows shared with the descriptors (set by ``train_detection_only``), so
        decoupled weight decay or optimiser state never moves them; runs before every pass and every state dict."""
        held = getattr(self, "_shared_rows", ())
        if not held:
            return
        with torch.no_grad():
            for name, value, mask in held:
                p = self.get_parameter(name)
                p.copy_(torch.where(self.get_buffer(mask), self.get_buffer(value), p))

    def _prepare(self, images: Tensor) -> Tensor:
        """The normalised batch, zero-padded at the bottom/right to a multiple of ``size_multiple``."""
        if images.dim() != 4 or images.shape[1] != 3:
            raise ValueError(f"{type(self).__name__} expects RGB images (B,3,H,W), got {tuple(images.shape)}")
        self._restore_shared_rows()
        h, w = images.shape[-2:]
        x = images
        if self._mean is not None:
            x = (x - self._mean.to(x.dtype)) / self._std.to(x.dtype)
        m = self.size_multiple
        pad_h, pad_w = (-h) % m, (-w) % m
        if pad_h or pad_w:
            x = F.pad(x, (0, pad_w, 0, pad_h), value=0.0)
        return x

    def _crop(self, out: Tensor, x: Tensor, hw: tuple[int, int]) -> Tensor:
        if out.dim() != 4 or out.shape[1] != 1 or out.shape[-2:] != x.shape[-2:]:
            raise RuntimeError(
                f"{type(self).__name__} returned logits {tuple(out.shape)}, expected (B,1,{x.shape[-2]},{x.shape[-1]})"
            )
        return out[..., : hw[0], : hw[1]].float()

    def forward(self, images: Tensor) -> Tensor:
        """Dense keypoint logits.

        Args:
            images: ``(B,3,H,W)`` RGB in [0, 1].

        Returns:
            ``(B,1,H,W)`` float32 logits.
        """
        x = self._prepare(images)
        return self._crop(self.logits(x), x, images.shape[-2:])

    def dense_maps(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """Logits ``(B,1,H',W')`` and dense descriptors ``(B,D,h,w)`` of a normalised, padded batch, one pass."""
        raise NotImplementedError(f"{type(self).__name__} has no descriptors of its own (descriptor_dim = 0)")

    def dense(self, images: Tensor) -> tuple[Tensor, Tensor]:
        """Keypoint logits and the detector's own dense descriptors from one network pass.

        Args:
            images: ``(B,3,H,W)`` RGB in [0, 1].

        Returns:
            logits ``(B,1,H,W)`` float32 (what :meth:`forward` returns) and descriptors ``(B,D,h,w)`` as the network
            gives them, on the grid of the padded batch (padding is at the bottom/right, so image pixel ``(x, y)``
            is the padded batch's pixel ``(x, y)``; ``h = H_padded / stride`` for a map at ``1/stride``). Pass them
            to :meth:`describe`; they are not necessarily normalised.
        """
        x = self._prepare(images)
        logits, descriptors = self.dense_maps(x)
        return self._crop(logits, x, images.shape[-2:]), descriptors

    def describe(self, descriptors: Tensor, keypoints: Tensor) -> Tensor:
        """The detector's descriptors at keypoints, sampled the way its upstream implementation samples them.

        Args:
            descriptors: ``(B,D,h,w)`` from :meth:`dense`.
            keypoints: ``(B,K,2)`` ``(x, y)`` image pixels (pixel centres at integers).

        Returns:
            ``(B,K,D)`` L2-normalised descriptors, differentiable with respect to ``descriptors``.
        """
        raise NotImplementedError(f"{type(self).__name__} has no descriptors of its own (descriptor_dim = 0)")

    def detection_parameters(self) -> dict[str, slice | None]:
        """The parameters (names as in ``named_parameters()``) that make the keypoint map and nothing else.

        ``None`` means the whole tensor; a ``slice`` selects the rows (output channels) of a tensor that also makes
        the descriptors (DISK's last convolution emits descriptors and heatmap together). Everything not named here
        is shared with the descriptors. The default is every parameter (a detection-only network).
        """
        return {name: None for name, _ in self.named_parameters()}

    def unused_parameters(self, dense: bool = False) -> list[str]:
        """Parameters (names as in ``named_parameters()``) that :meth:`forward` (``dense=False``) or :meth:`dense`
        (``dense=True``) never uses: a descriptor head that only :meth:`describe` runs at keypoints, a matcher.

        No loss on those maps reaches them, so :class:`~semavoid.distill.DistillationModule` freezes them (they would
        get no gradient anyway) and DDP does not wait for their gradients. The default is none.
        """
        return []

    def train(self, mode: bool = True) -> Detector:
        """``nn.Module.train``; modules :func:`~semavoid.detectors.train_detection_only` froze stay in eval mode."""
        super().train(mode)
        for name in getattr(self, "_frozen_modules", ()):
            self.get_submodule(name).train(False)
        return self

    def set_autocast(self, dtype: torch.dtype | None) -> torch.dtype | None:
        """Set the dtype of the detector's own CUDA autocast (``None``: none); return the previous setting.

        Only detectors that open an autocast context inside their forward need it (kornia's DeDoDe does, and an
        inner context overrides the caller's): :class:`semavoid.callbacks.DetectorPrecision` calls it with the
        trainer's precision so that such a detector trains in the precision Lightning (and its gradient scaler)
        expects. The default does nothing and returns ``None``: a detector without its own autocast follows the
        caller's.
        """
        return None

    @torch.no_grad()
    def detect(self, images: Tensor, num_keypoints: int, *, nms: int = 0, border: int = 0) -> tuple[Tensor, Tensor]:
        """Top-``num_keypoints`` keypoints ``(B,K,2)`` (x, y pixels) and their logits ``(B,K)``."""
        return select_keypoints(self(images), num_keypoints, nms=nms, border=border)
