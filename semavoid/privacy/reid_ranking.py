"""Person re-identification as a ranking, on any person crops: embeddings by torchreid (OSNet, as the paper) or
any torch module, then CMC Rank-k and mAP of queries against a gallery over cosine distances (the Market-1501/PRW
protocol). The privacy audit's probe on PRW frames (:mod:`semavoid.privacy.reid_probe`, the paper's Table 2) is
built on it."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ..detectors.base import IMAGENET_MEAN, IMAGENET_STD
from ..errors import ConfigError, DataError, MissingResourceError

__all__ = ["ColorHistogram", "ReidEmbedder", "crop_box", "rank_accuracy"]


class ColorHistogram(nn.Module):
    """A classic appearance baseline that needs no weights: joint colour histograms of horizontal stripes.

    ``(B,3,H,W)`` RGB in [0,1] -> ``(B, stripes * bins**3)``. Weak on real re-identification data (no learned
    invariance), but it lets the probe run, and be tested, offline.

    Args:
        stripes: horizontal bands (head, torso, legs... as ELF/LOMO-style descriptors).
        bins: histogram bins per channel.
    """

    def __init__(self, stripes: int = 6, bins: int = 4):
        super().__init__()
        self.stripes, self.bins = int(stripes), int(bins)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(B,3,H,W)`` in [0,1] -> ``(B, stripes*bins**3)`` (each stripe's histogram sums to 1)."""
        q = (x.clamp(0, 1) * (self.bins - 1e-6)).long()
        code = (q[:, 0] * self.bins + q[:, 1]) * self.bins + q[:, 2]  # (B,H,W) joint colour bin
        band = (torch.arange(x.shape[-2], device=x.device) * self.stripes // x.shape[-2]).view(1, -1, 1)
        idx = (band * self.bins**3 + code).flatten(1)
        hist = torch.zeros(x.shape[0], self.stripes * self.bins**3, device=x.device).scatter_add_(
            1, idx, torch.ones_like(idx, dtype=torch.float32)
        )
        return hist / (x.shape[-1] * x.shape[-2] / self.stripes)


def crop_box(image: np.ndarray, box: Sequence[float], min_side: int = 4) -> np.ndarray | None:
    """The ``x0,y0,x1,y1`` box of an ``(H,W,3)`` image, clipped to it; None when under ``min_side`` pixels."""
    h, w = image.shape[:2]
    x0, y0 = max(0, int(np.floor(box[0]))), max(0, int(np.floor(box[1])))
    x1, y1 = min(w, int(np.ceil(box[2]))), min(h, int(np.ceil(box[3])))
    if x1 - x0 < min_side or y1 - y0 < min_side:
        return None
    return image[y0:y1, x0:x1].copy()  # a view would keep the whole frame alive


class ReidEmbedder:
    """Person crops -> L2-normalised embeddings ``(N,D)``.

    Args:
        backend: ``"torchreid"`` (``torchreid``'s ``FeatureExtractor``: ``model`` is its name, e.g. ``osnet_x1_0``,
            ``weights`` a re-id checkpoint from its model zoo, e.g. OSNet trained on Market-1501) or ``"torch"``
            (``model`` a module, a ``{_target_: ...}`` config, or None for :class:`ColorHistogram`; ``weights`` an
            optional state-dict file).
        crop_size: ``(H,W)`` every crop is resized to (torchreid's default 256x128).
        device: where the network runs.
        batch_size: crops per forward pass.
    """

    def __init__(
        self,
        backend: str = "torchreid",
        model: Any = "osnet_x1_0",
        weights: str = "",
        crop_size: Sequence[int] = (256, 128),
        device: str = "cpu",
        batch_size: int = 64,
    ):
        self.backend, self.crop_size, self.batch_size = backend, (int(crop_size[0]), int(crop_size[1])), batch_size
        self.device = torch.device(device)
        if backend == "torchreid":
            self.net = self._torchreid(str(model), weights, self.crop_size, device)
        elif backend == "torch":
            self.net = self._module(model, weights).eval().to(self.device)
        else:
            raise ConfigError(f"reid backend must be 'torchreid' or 'torch', got {backend!r}")

    @staticmethod
    def _torchreid(name: str, weights: str, crop_size: tuple[int, int], device: str) -> Any:
        if not weights:
            raise ConfigError(
                "the torchreid re-id probe needs weights=<a re-id checkpoint from torchreid's model zoo, e.g. "
                "osnet_x1_0 trained on Market-1501>; without it torchreid would use ImageNet weights, not re-id ones"
            )
        from .._torchvision import guard_import

        guard_import()  # torchreid imports torchvision, which may be installed after semavoid was imported
        try:
            from torchreid.utils import FeatureExtractor  # deep-person-reid installed from its repository
        except ImportError:
            try:
                from torchreid.reid.utils import FeatureExtractor  # the PyPI package's layout
            except ImportError:
                raise MissingResourceError("the reid probe's torchreid back-end needs: pip install torchreid") from None
        if not Path(weights).is_file():
            raise MissingResourceError(f"re-id weights {weights} not found")
        return FeatureExtractor(
            model_name=name, model_path=weights, image_size=tuple(crop_size), device=device, verbose=False
        )

    @staticmethod
    def _module(model: Any, weights: str) -> nn.Module:
        if model is None:
            net: nn.Module = ColorHistogram()
        elif isinstance(model, nn.Module):
            net = model
        elif isinstance(model, Mapping):
            from ..config import instantiate_config

            net = instantiate_config(model)
        else:
            raise ConfigError(f"reid model for the torch backend must be a module or a _target_ config, got {model!r}")
        if weights:
            from ..io.weights import read_weights

            try:
                net.load_state_dict(read_weights(weights, "re-id model"))
            except RuntimeError as exc:
                raise DataError(f"re-id weights {weights} do not fit the model: {str(exc)[:300]}") from None
        return net

    @torch.no_grad()
    def __call__(self, crops: Sequence[np.ndarray]) -> np.ndarray:
        """``(h,w,3)`` uint8 RGB crops of any size -> ``(N,D)`` float32, unit norm."""
        if not crops:
            return np.zeros((0, 0), np.float32)
        out = []
        for i in range(0, len(crops), self.batch_size):
            chunk = crops[i : i + self.batch_size]
            if self.backend == "torchreid":
                feats = self.net([np.ascontiguousarray(c) for c in chunk])  # it resizes and normalises itself
            else:
                h, w = self.crop_size
                x = torch.from_numpy(np.stack([cv2.resize(c, (w, h), interpolation=cv2.INTER_LINEAR) for c in chunk]))
                x = x.to(self.device).permute(0, 3, 1, 2).float() / 255
                if not isinstance(self.net, ColorHistogram):
                    mean = torch.tensor(IMAGENET_MEAN, device=x.device).view(1, 3, 1, 1)
                    x = (x - mean) / torch.tensor(IMAGENET_STD, device=x.device).view(1, 3, 1, 1)
                feats = self.net(x)
            out.append(F.normalize(torch.as_tensor(feats).float().flatten(1), dim=1).cpu())
        return torch.cat(out).numpy()


def rank_accuracy(
    query: np.ndarray,
    query_ids: Sequence[int],
    query_cams: Sequence[int],
    query_frames: Sequence[str],
    gallery: np.ndarray,
    gallery_ids: Sequence[int],
    gallery_cams: Sequence[int],
    gallery_frames: Sequence[str],
    ranks: Sequence[int] = (1, 5, 10),
    cross_camera: bool = True,
) -> dict[str, float]:
    """CMC Rank-k accuracy (%) and mAP (%) of queries against a gallery, by cosine distance.

    A query row of NaN is a person the attacker could not even crop (no detection): a miss at every rank. For each
    query the gallery entries of its own frame are ignored and, with ``cross_camera`` (Market-1501's protocol), so
    are those of the same identity seen by the same camera. Queries whose identity is then absent from the gallery
    cannot be ranked and are left out (counted in ``queries_unrankable``).

    Args:
        query: ``(Q,D)`` unit-norm embeddings. gallery: ``(G,D)``. ``*_ids``, ``*_cams``, ``*_frames``: per row.
    """
    q_ids, q_cams, g_ids, g_cams = (np.asarray(v) for v in (query_ids, query_cams, gallery_ids, gallery_cams))
    g_frames = np.asarray(gallery_frames)
    hits = np.zeros((len(query), max(ranks)), bool)
    aps, used, unrankable = [], np.zeros(len(query), bool), 0
    dist = 1.0 - np.nan_to_num(query, nan=0.0) @ gallery.T if len(gallery) else np.zeros((len(query), 0))
    for i in range(len(query)):
        keep = g_frames != query_frames[i]
        if cross_camera:
            keep &= ~((g_ids == q_ids[i]) & (g_cams == q_cams[i]))
        match = g_ids[keep] == q_ids[i]
        if not match.any():
            unrankable += 1
            continue
        used[i] = True
        if np.isnan(query[i]).any():
            aps.append(0.0)
            continue
        order = np.argsort(dist[i][keep], kind="stable")
        m = match[order]
        first = int(np.argmax(m))
        hits[i, first:] = True
        precision = np.cumsum(m) / np.arange(1, len(m) + 1)
        aps.append(float((precision * m).sum() / m.sum()))
    n = int(used.sum())
    out = {f"rank{k}": 100.0 * hits[used, k - 1].mean() if n else float("nan") for k in ranks}
    out |= {"mAP": 100.0 * float(np.mean(aps)) if n else float("nan"), "queries": float(n)}
    return out | {"queries_unrankable": float(unrankable)}
