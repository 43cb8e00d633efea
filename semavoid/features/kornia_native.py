"""Baselines by kornia's own extraction, with their native descriptors: DISK, ALIKED, XFeat and
Key.Net + AffNet + HardNet (``features=disk|aliked|xfeat|keynet``).

These are the published methods as kornia runs them (their own NMS, sub-pixel refinement, resizing and descriptor
sampling), next to ``detector`` rows, which take the top-k of a semavoid detector's logit map. ``exclude`` (the
``+SN`` filter) is applied to kornia's maxima, the way kornia's own detectors apply a mask (Key.Net takes it
natively), and the budget is then filled from the allowed ones: every candidate kornia finds is computed, the
excluded ones dropped, the best ``max_keypoints`` kept.
"""

from __future__ import annotations

import os
from abc import abstractmethod
from typing import Any, ClassVar
from urllib.parse import urlparse

import kornia
import numpy as np
import torch
from kornia.feature import ALIKED, KeyNetAffNetHardNet, XFeat, get_laf_center, laf_is_filled
from torch import Tensor

from ..detectors import Detector, build_detector
from ..io.weights import hub_cache_dir, read_named_weights, state_sha1
from .base import FeatureMethod, Features, register_features

__all__ = ["DiskFeatures", "AlikedFeatures", "XFeatFeatures", "KeyNetAffNetHardNetFeatures"]

_ALL = 1 << 30  # "no budget" for kornia's top-k arguments: every candidate, the budget is applied after `exclude`


def _allowed(keypoints: np.ndarray, exclude: np.ndarray) -> np.ndarray:
    """bool ``(N,)``: the keypoints whose nearest pixel is not excluded."""
    h, w = exclude.shape
    x = np.clip(np.rint(keypoints[:, 0]).astype(int), 0, w - 1)
    y = np.clip(np.rint(keypoints[:, 1]).astype(int), 0, h - 1)
    return ~exclude[y, x]


def _as_batch(image: np.ndarray, device: torch.device) -> Tensor:
    """``(H,W,3)`` uint8 -> ``(1,3,H,W)`` float in [0, 1], the input every kornia extractor here takes."""
    return torch.from_numpy(np.ascontiguousarray(image)).to(device).permute(2, 0, 1)[None].float() / 255


class _KorniaFeatures(FeatureMethod):
    """kornia's extraction on one image; the weights go through the semavoid detector of the same name.

    Args:
        max_keypoints: budget.
        weights: a kornia weight name or a local file in kornia's layout (see the detector of the same name).
        device: where kornia runs.
    """

    detector: ClassVar[str]

    def __init__(self, max_keypoints: int, weights: str, device: str = "cpu", **options: Any):
        super().__init__(max_keypoints)
        self.weights, self.device = str(weights), torch.device(device)
        loaded = build_detector({"name": self.detector, "weights": self.weights, **options})
        self._weights_sha1 = state_sha1(loaded)
        self.model = self._kornia_model(loaded).eval().to(self.device)

    @abstractmethod
    def _kornia_model(self, loaded: Detector) -> torch.nn.Module:
        """kornia's extractor holding the weights of ``loaded``."""

    @abstractmethod
    def _candidates(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """All of kornia's keypoints ``(N,2)`` xy, scores ``(N,)`` and descriptors ``(N,D)`` for ``x (1,3,H,W)``."""

    def extract(self, image: np.ndarray, exclude: np.ndarray | None = None) -> Features:
        x = _as_batch(image, self.device)
        with torch.inference_mode():
            kp, sc, desc = (t.float().cpu().numpy() for t in self._candidates(x))
        if exclude is not None and len(kp):
            ok = _allowed(kp, np.asarray(exclude, bool))
            kp, sc, desc = kp[ok], sc[ok], desc[ok]
        return Features.sorted(kp, sc, np.ascontiguousarray(desc.T, np.float32), self.max_keypoints)

    def identity_extra(self) -> dict[str, Any]:
        return {"weights_sha1": self._weights_sha1}


@register_features("disk")
class DiskFeatures(_KorniaFeatures):
    """kornia's ``DISK``: strict maxima of the heatmap in a ``window_size`` window above ``score_threshold``,
    128-D descriptors at their pixels (``pad_if_not_divisible=True``); the ``max_keypoints`` best by heatmap.

    Args:
        max_keypoints: budget.
        weights: ``depth`` | ``epipolar`` | a file.
        window_size: NMS window.
        score_threshold: heatmap value a keypoint must exceed.
        device: where kornia runs.
    """

    detector = "disk"

    def __init__(
        self,
        max_keypoints: int = 2048,
        weights: str = "depth",
        window_size: int = 5,
        score_threshold: float = 0.0,
        device: str = "cpu",
    ):
        self.window_size, self.score_threshold = int(window_size), float(score_threshold)
        super().__init__(max_keypoints, weights, device)

    def _kornia_model(self, loaded: Detector) -> torch.nn.Module:
        return loaded.net

    def _candidates(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        f = self.model(x, n=None, window_size=self.window_size, score_threshold=self.score_threshold,
                       pad_if_not_divisible=True)[0]  # fmt: skip
        return f.keypoints, f.detection_scores, f.descriptors


@register_features("aliked")
class AlikedFeatures(_KorniaFeatures):
    """kornia's ``ALIKED``: sub-pixel keypoints (strict maxima, soft-argmax refined) and SDDH descriptors.

    ``detection_threshold <= 0`` is kornia's top-k mode (the ``max_keypoints`` strongest maxima); a positive one
    its threshold mode (the maxima above it, then the best ``max_keypoints``).

    Args:
        max_keypoints: budget.
        weights: ``aliked-n16`` | ``aliked-n16rot`` | ``aliked-n32`` | ``aliked-t16`` | a file (with ``model_name``).
        model_name: the architecture (a weight name sets it).
        detection_threshold: see above.
        nms_radius: NMS radius (window ``2 r + 1``).
        device: where kornia runs.
    """

    detector = "aliked"

    def __init__(
        self,
        max_keypoints: int = 2048,
        weights: str = "aliked-n16",
        model_name: str | None = None,
        detection_threshold: float = 0.0,
        nms_radius: int = 2,
        device: str = "cpu",
    ):
        self.detection_threshold, self.nms_radius = float(detection_threshold), int(nms_radius)
        super().__init__(max_keypoints, weights, device, **({} if model_name is None else {"model_name": model_name}))

    def _kornia_model(self, loaded: Detector) -> torch.nn.Module:
        net = ALIKED(loaded.model_name, _ALL, self.detection_threshold, self.nms_radius)
        net.load_state_dict(loaded.net.state_dict())
        self.model_name = loaded.model_name
        return net

    def _candidates(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        f = self.model(x)[0]
        return f.keypoints, f.keypoint_scores, f.descriptors

    def identity_value(self, name: str, value: Any) -> Any:
        # the architecture the weights implied when none was given
        return self.model_name if name == "model_name" else super().identity_value(name, value)


@register_features("xfeat")
class XFeatFeatures(_KorniaFeatures):
    """kornia's ``XFeat.detectAndCompute``: the image resized to multiples of 32, strict 5x5 maxima of the keypoint
    heatmap above ``detection_threshold``, scored by heatmap x reliability; 64-D descriptors (bicubic).

    Args:
        max_keypoints: budget.
        weights: ``xfeat`` | a file.
        detection_threshold: heatmap value a keypoint must exceed (kornia's default 0.05).
        device: where kornia runs.
    """

    detector = "xfeat"

    def __init__(
        self, max_keypoints: int = 2048, weights: str = "xfeat", detection_threshold: float = 0.05, device: str = "cpu"
    ):
        self.detection_threshold = float(detection_threshold)
        super().__init__(max_keypoints, weights, device)

    def _kornia_model(self, loaded: Detector) -> torch.nn.Module:
        xfeat = XFeat(top_k=_ALL, detection_threshold=self.detection_threshold)
        xfeat.net.load_state_dict(loaded.net.state_dict())
        return xfeat

    def _candidates(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        f = self.model.detectAndCompute(x, top_k=_ALL)[0]
        return f["keypoints"], f["scores"], f["descriptors"]


def _keynet_weights(upright: bool) -> dict[str, list[str]]:
    """kornia's pretrained weights ``KeyNetAffNetHardNet`` loads (name -> URLs, whose basename is the cache file)."""
    from kornia.feature.affine_shape import urls as affnet
    from kornia.feature.hardnet import urls as hardnet
    from kornia.feature.keynet import KeyNet_URL
    from kornia.feature.orientation import urls as orinet

    out = {"KeyNet": KeyNet_URL, "AffNet": affnet["affnet"], "HardNet": hardnet["liberty_aug"]}
    if not upright:
        out["OriNet"] = orinet["orinet"]
    return {k: list(v) if isinstance(v, (list, tuple)) else [v] for k, v in out.items()}


@register_features("keynet")
class KeyNetAffNetHardNetFeatures(FeatureMethod):
    """kornia's ``KeyNetAffNetHardNet``: Key.Net maxima on a 6-level pyramid, AffNet affine shape, OriNet
    orientation (unless ``upright``), 128-D HardNet descriptors of 32x32 patches; ``exclude`` is kornia's mask.

    The pretrained weights are kornia's (``keynet_pytorch.pth``, ``AffNet.pth``, ``OriNet.pth``,
    ``checkpoint_liberty_with_aug.pth``), fetched into the torch hub cache on first use; offline, the error names
    the missing file, its URL and the cache directory.

    Args:
        max_keypoints: budget (kornia's ``num_features``).
        upright: skip OriNet.
        scale_laf: kornia's multiplier of the frames before description.
        device: where kornia runs.
    """

    def __init__(self, max_keypoints: int = 2048, upright: bool = False, scale_laf: float = 1.0, device: str = "cpu"):
        super().__init__(max_keypoints)
        self.upright, self.scale_laf, self.device = bool(upright), float(scale_laf), torch.device(device)
        for name, urls in _keynet_weights(self.upright).items():
            # fetched (or refused, in one line) by semavoid's reader first: into the same cache file kornia reads,
            # so kornia's constructor below finds them and never waits on its download retries
            if not (hub_cache_dir() / os.path.basename(urlparse(urls[-1]).path)).is_file():
                read_named_weights(urls, f"{name} (for features=keynet)")
        self.model = KeyNetAffNetHardNet(self.max_keypoints, self.upright, self.device, self.scale_laf).eval()
        self._weights_sha1 = state_sha1(self.model)

    def extract(self, image: np.ndarray, exclude: np.ndarray | None = None) -> Features:
        x = _as_batch(image, self.device)
        mask = None if exclude is None else torch.from_numpy(~np.asarray(exclude, bool))[None, None].to(self.device)
        with torch.inference_mode():
            lafs, responses, descs = self.model(kornia.color.rgb_to_grayscale(x), mask)
            filled = laf_is_filled(lafs)[0]
            kp, sc, desc = get_laf_center(lafs)[0][filled], responses[0][filled], descs[0][filled]
        kp, sc, desc = (t.float().cpu().numpy() for t in (kp, sc, desc))
        return Features.sorted(kp, sc, np.ascontiguousarray(desc.T, np.float32), self.max_keypoints)

    def identity_extra(self) -> dict[str, Any]:
        return {"weights_sha1": self._weights_sha1}
