"""``matcher=lightglue``: kornia's LightGlue network with the weights trained for the compared local feature.

The network is kornia's ``LightGlue`` called as kornia's ``LightGlueMatcher`` calls it (keypoints unchanged, pixel
centres at integers, and the image size ``(W, H)`` of each image). ``matcher.weights=null`` is kornia's own
``LightGlue(features)``, pretrained file, mirrors and torch hub cache included (offline, a one-line error repeats
kornia's URL and cache path); what kornia lacks is loading a file of one's own, so ``matcher.weights=<file>`` builds
kornia's architecture of those weights and loads the file strictly in the official layout (cvg/LightGlue's
``self_attn.<i>`` / ``cross_attn.<i>`` keys, XFeat's ``matcher.`` prefix).

Which weights: ``matcher.features``, else the features config's ``lightglue`` key, else the one trained for the
compared method (:func:`lightglue_features_of`): a student that kept its base detector's descriptors is matched with
that detector's weights.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

import numpy as np
import torch
from kornia.feature import LightGlue

from ...detectors import ALIKEDDetector, DISKDetector, SuperPointDetector, XFeatDetector
from ...errors import ConfigError, DataError, MissingResourceError
from ...features import FeatureMethod, Features
from ...features.dense import DetectorFeatures
from ...features.descriptors import DeDoDeDescriptor, OwnDescriptor
from ...features.kornia_native import AlikedFeatures, DiskFeatures, KeyNetAffNetHardNetFeatures, XFeatFeatures
from ...features.opencv import SiftFeatures
from ...io.weights import hub_cache_dir, read_weights, state_sha1
from .matchers import ImageSize, Matcher, register_matcher

__all__ = [
    "LightGlueConfig",
    "LightGlueMatcher",
    "LIGHTGLUE_WEIGHTS",
    "USABLE",
    "lightglue_features_of",
    "official_state",
]

LIGHTGLUE_WEIGHTS = sorted(LightGlue.features)  # kornia's weight names
# these read per-keypoint scales and orientations (or affine frames), which semavoid's features do not store
_NEEDS_FRAMES = sorted(n for n, c in LightGlue.features.items() if c.get("add_scale_ori") or c.get("add_laf"))
USABLE = [n for n in LIGHTGLUE_WEIGHTS if n not in _NEEDS_FRAMES]


@dataclass
class LightGlueConfig:
    """``matcher`` section of ``matcher=lightglue`` (kornia's names).

    Attributes:
        features: which LightGlue weights (``disk``, ``aliked``, ``dedodeb``...); None: the compared method's.
        weights: None: kornia's pretrained file (torch hub cache, downloaded on first use); or a local file / URL
            in the official key layout.
        filter_threshold: matches scoring below it are dropped (None: kornia's value for the weights).
        depth_confidence: early stopping, -1 off (None: kornia's value for the weights).
        width_confidence: point pruning, -1 off (None: kornia's value for the weights).
        device: where LightGlue runs.
    """

    name: str = "lightglue"
    features: str | None = None
    weights: str | None = None
    filter_threshold: float | None = 0.1
    depth_confidence: float | None = -1.0
    width_confidence: float | None = -1.0
    device: str = "cpu"


def _detector_weights(detector: Any) -> str | None:
    if isinstance(detector, DISKDetector):
        return "disk"
    if isinstance(detector, ALIKEDDetector):
        return "aliked" if detector.descriptor_dim == 128 else None  # aliked-t16's 64-D descriptors fit no weights
    if isinstance(detector, XFeatDetector):
        return "xfeat"
    if isinstance(detector, SuperPointDetector):
        return "superpoint"
    return None


def lightglue_features_of(method: FeatureMethod) -> str | None:
    """kornia's name of the LightGlue weights trained for ``method``'s descriptors, or None.

    DISK, ALIKED (the 128-D models), XFeat and SIFT are their own; Key.Net + AffNet + HardNet is
    ``keynet_affnet_hardnet``; a ``detector`` with DeDoDe B/G descriptors is ``dedodeb``/``dedodeg``, one with its
    own descriptors (DISK, ALIKED, XFeat, SuperPoint, or a student that kept its base detector's) is the base
    detector's.
    """
    named = {DiskFeatures: "disk", XFeatFeatures: "xfeat", SiftFeatures: "sift"}
    named[KeyNetAffNetHardNetFeatures] = "keynet_affnet_hardnet"
    if type(method) in named:
        return named[type(method)]
    if isinstance(method, AlikedFeatures):
        return "aliked" if method.model_name != "aliked-t16" else None
    if isinstance(method, DetectorFeatures):
        if isinstance(method.descriptor, DeDoDeDescriptor):
            return f"dedode{method.descriptor.kind.lower()}"
        if isinstance(method.descriptor, OwnDescriptor):
            return _detector_weights(method.detector)
    return None


def _from_official(state: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The official key layout (``self_attn.<i>.``, ``cross_attn.<i>.``, XFeat's ``matcher.`` prefix) -> kornia's."""
    out = {}
    for k, v in state.items():
        k = k.removeprefix("matcher.")
        out[re.sub(r"^(self_attn|cross_attn)\.(\d+)\.", r"transformers.\2.\1.", k)] = v
    return out


def official_state(net: LightGlue) -> dict[str, torch.Tensor]:
    """``net``'s state dict in the official key layout (what cvg/LightGlue releases), e.g. to save trained weights."""
    return {
        re.sub(r"^transformers\.(\d+)\.(self_attn|cross_attn)\.", r"\2.\1.", k): v for k, v in net.state_dict().items()
    }


def _read_local(features: str, weights: str) -> dict[str, torch.Tensor]:
    """The state dict of a local file / URL ``weights`` (what kornia cannot load: a file of one's own)."""
    if urlparse(weights).scheme not in ("http", "https") and not Path(weights).is_file():
        raise MissingResourceError(
            f"LightGlue weights not found: matcher.weights={weights!r}; give a file with {features!r} weights in the "
            f"official key layout (cvg/LightGlue's releases), or set matcher.weights=null for kornia's pretrained "
            f"ones (downloaded into {hub_cache_dir()})"
        )
    return read_weights(weights, f"LightGlue {features}")


def _pretrained(features: str, options: Mapping[str, float]) -> LightGlue:
    """kornia's ``LightGlue(features)``: its pretrained file through the torch hub cache (downloaded on first use)."""
    try:
        net = LightGlue(features, **options)
    except (RuntimeError, OSError) as exc:
        reason = " ".join(str(exc).split())  # kornia's downloader names the URL and the cache path
        if "state_dict" in reason:  # downloaded, but not kornia's architecture of these weights
            raise DataError(
                f"kornia's cached LightGlue {features!r} file does not fit its network ({reason[:300]}); delete it "
                f"from {hub_cache_dir()} to download it again"
            ) from None
        raise MissingResourceError(
            f"LightGlue {features!r} weights are not cached and could not be downloaded ({reason}); fetch that URL "
            "to that cache path on a machine with internet, or give a local copy as matcher.weights=<file>"
        ) from None
    if net.training:  # kornia leaves a model whose file lacks learned weights in training mode
        raise DataError(
            f"kornia's cached LightGlue {features!r} file lacks learned weights; delete it from {hub_cache_dir()} "
            "to download it again"
        )
    return net


def _load(net: LightGlue, state: Mapping[str, torch.Tensor], source: str, features: str) -> None:
    """Load strictly; only derived buffers (``confidence_thresholds``) may be absent from the file."""
    state = _from_official(state)
    own = net.state_dict()
    params = {k for k, _ in net.named_parameters()}
    missing, unexpected = sorted(params - set(state)), sorted(set(state) - set(own))
    wrong = sorted(k for k in set(state) & set(own) if state[k].shape != own[k].shape)
    if missing or unexpected or wrong:
        raise DataError(
            f"{source} does not hold LightGlue {features!r} weights in the official layout: "
            f"missing {missing[:3]}, unexpected {unexpected[:3]}, wrong shape {wrong[:3]} "
            f"({len(missing)}/{len(unexpected)}/{len(wrong)} keys)"
        )
    net.load_state_dict({**own, **state})


class LightGlueMatcher(Matcher):
    """kornia's LightGlue with the weights trained for one local feature.

    Args:
        features: kornia's weight name (:data:`USABLE`: ``aliked``, ``dedodeb``, ``dedodeg``, ``disk``,
            ``raco-aliked``, ``superpoint``, ``xfeat``).
        weights: None: kornia's pretrained file through the torch hub cache; or a local file / URL in the official
            key layout (loaded strictly).
        filter_threshold, depth_confidence, width_confidence: kornia's ``LightGlue`` options (None: its value for
            these weights).
        device: where the network runs.

    Raises:
        ConfigError: unknown weights, or weights that need keypoint scales/orientations.
        MissingResourceError: a missing local file, or the pretrained file neither cached nor downloadable (the
            message names kornia's URL and cache path).
        DataError: a file that is not LightGlue weights of ``features`` in the official layout, or kornia's cached
            file lacking learned weights.
    """

    name = "lightglue"

    def __init__(
        self,
        features: str,
        weights: str | None = None,
        filter_threshold: float | None = 0.1,
        depth_confidence: float | None = -1.0,
        width_confidence: float | None = -1.0,
        device: str = "cpu",
    ):
        features = str(features).lower()
        if features in _NEEDS_FRAMES:
            raise ConfigError(
                f"LightGlue {features!r} weights read each keypoint's scale and orientation, which semavoid's "
                f"features (keypoints, scores, descriptors) do not store; LightGlue here takes {', '.join(USABLE)} "
                "(or use matcher=mnn)"
            )
        if features not in USABLE:
            raise ConfigError(f"unknown LightGlue weights {features!r}; valid: {', '.join(USABLE)}")
        options = {"filter_threshold": filter_threshold, "depth_confidence": depth_confidence}
        options["width_confidence"] = width_confidence
        options = {k: float(v) for k, v in options.items() if v is not None}
        if weights is None:
            net, self.source = _pretrained(features, options), f"kornia:{features}"
        else:
            preset = {k: v for k, v in LightGlue.features[features].items() if k != "weights"}
            # features=None: kornia builds the architecture and downloads nothing; the file is loaded below
            net, self.source = LightGlue(None, **(preset | options)), str(weights)
            _load(net, _read_local(features, self.source), self.source, features)
        self.features, self.weights, self.device = features, weights, torch.device(device)
        self.net = net.eval().to(self.device)
        self._sha1 = state_sha1(self.net)

    def _inputs(self, f: Features, size: ImageSize) -> dict[str, torch.Tensor]:
        dim = self.net.conf.input_dim
        if f.descriptors.shape[0] != dim:
            raise ConfigError(
                f"LightGlue {self.features!r} weights take {dim}-D descriptors, the features have "
                f"{f.descriptors.shape[0]}-D ones: name the weights trained for them (matcher.features=...; valid: "
                f"{', '.join(USABLE)})"
            )
        return {
            "keypoints": torch.from_numpy(np.asarray(f.keypoints, np.float32))[None].to(self.device),
            "descriptors": torch.from_numpy(np.ascontiguousarray(f.descriptors.T, np.float32))[None].to(self.device),
            "image_size": torch.tensor([[int(size[0]), int(size[1])]], device=self.device),
        }

    def match(self, f0: Features, f1: Features, size0: ImageSize, size1: ImageSize) -> np.ndarray:
        if len(f0) < 2 or len(f1) < 2:  # as kornia's LightGlueMatcher: no match below two keypoints a side
            return np.zeros((0, 2), np.int64)
        with torch.inference_mode():
            pred = self.net({"image0": self._inputs(f0, size0), "image1": self._inputs(f1, size1)})
        return pred["matches"][0].cpu().numpy().astype(np.int64).reshape(-1, 2)

    def identity_value(self, name: str, value: Any) -> Any:
        # what the arguments resolved to: the weight file read (kornia:<name> for kornia's pretrained one, whose
        # content weights_sha1 records), kornia's preset for an option left at None
        if name in ("features", "weights"):
            return self.features if name == "features" else self.source
        if name in ("filter_threshold", "depth_confidence", "width_confidence"):
            return getattr(self.net.conf, name)
        return super().identity_value(name, value)

    def identity_extra(self) -> dict[str, Any]:
        return super().identity_extra() | {"weights_sha1": self._sha1}

    @property
    def label(self) -> str:
        return f"lightglue:{self.features}"


@register_matcher("lightglue", LightGlueConfig)
def _build_lightglue(conf: LightGlueConfig, method: FeatureMethod, spec: Mapping[str, Any]) -> Matcher:
    features = conf.features or spec.get("lightglue") or lightglue_features_of(method)
    if not features:
        raise ConfigError(
            f"no LightGlue weights are trained for the features {spec.get('label') or type(method).__name__}; name "
            f"the weights with matcher.features=<name> or 'lightglue: <name>' in the features config, one of "
            f"{', '.join(USABLE)} (or use matcher=mnn)"
        )
    options = {k: getattr(conf, k) for k in ("weights", "filter_threshold", "depth_confidence", "width_confidence")}
    return LightGlueMatcher(str(features), device=conf.device, **options)
