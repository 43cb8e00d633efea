"""The stages of a map that semavoid computes itself: features of every image and matches of every pair, each
cached in its hloc-layout file so an interrupted run resumes."""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from ..errors import DataError
from ..eval.core.cache import FeatureCache
from ..eval.matching.matchers import Matcher
from ..features import Features
from ..io.images import file_source, read_rgb
from .matches import MAX_HLOC_KEYPOINTS, OVERWRITE_HINT, has_matches, open_matches, read_matches, write_matches

log = logging.getLogger("semavoid.maps")

__all__ = ["extract_all", "match_all", "match_scores", "features_digest"]

Size = tuple[int, int]


def _check(name: str, feats: Features) -> None:
    if not np.isfinite(feats.keypoints).all():
        raise DataError(f"{name}: the feature method returned NaN or infinite keypoints")
    if len(feats) > MAX_HLOC_KEYPOINTS:
        raise DataError(f"{name}: {len(feats)} keypoints, more than hloc's int16 matches index ({MAX_HLOC_KEYPOINTS})")


def extract_all(
    cache: FeatureCache, image_dir: Path, names: Sequence[str], masks: Mapping[str, np.ndarray]
) -> tuple[dict[str, Features], dict[str, Size], list[str]]:
    """Features and ``(W, H)`` of every readable image through ``cache`` (``features.h5``); unreadable images are
    skipped, logged and returned by name.

    Raises:
        DataError: a class mask of another size than its image; the feature method returned NaN or infinite
            keypoints, or more than hloc's matches can index.
    """
    feats, sizes, skipped = {}, {}, []
    for name in tqdm(names, desc="features", unit="img"):
        path = image_dir / name
        image = read_rgb(path)
        if image is None:
            log.warning("skipped %s: missing or not a decodable image", path)
            skipped.append(name)
            continue
        record: dict[str, Any] = {"source": file_source(path)}
        if name in masks:
            (mh, mw), (h, w) = masks[name].shape, image.shape[:2]
            if (mh, mw) != (h, w):
                raise DataError(
                    f"{name}: its class mask is {mw}x{mh} px, the image {w}x{h}: a mask has its image's size"
                )
            record["mask"] = masks[name]
        feats[name] = cache.get(name, lambda image=image: image, record)
        sizes[name] = (image.shape[1], image.shape[0])
        _check(name, feats[name])
    return feats, sizes, skipped


def match_scores(f0: Features, f1: Features, pairs: np.ndarray, metric: str) -> np.ndarray:
    """A similarity per match: the descriptors' cosine (``l2``) or ``1 - hamming / bits`` (binary)."""
    d0, d1 = f0.descriptors[:, pairs[:, 0]], f1.descriptors[:, pairs[:, 1]]
    if metric == "hamming":
        bits = d0.shape[0] * 8
        return 1 - np.unpackbits(d0 ^ d1, axis=0).sum(0) / bits
    d0, d1 = d0.astype(np.float32), d1.astype(np.float32)
    return (d0 * d1).sum(0) / np.maximum(np.linalg.norm(d0, axis=0) * np.linalg.norm(d1, axis=0), 1e-12)


def features_digest(feats: Features) -> str:
    """A short digest of an image's keypoints and descriptors: what its matches were computed from."""
    h = hashlib.sha1(np.ascontiguousarray(feats.keypoints).tobytes())
    h.update(np.ascontiguousarray(feats.descriptors).tobytes())
    return h.hexdigest()[:16]


def match_all(
    feats: Mapping[str, Features],
    sizes: Mapping[str, Size],
    pairs: list[tuple[str, str]],
    matcher: Matcher,
    metric: str,
    identity: str,
    out: Path,
    hint: str = OVERWRITE_HINT,
) -> dict[tuple[str, str], np.ndarray]:
    """Matches of every pair, in ``matches.h5``: a pair already there is read back, unless either image's features
    changed since (an edited image extracted anew), then it is matched again. ``hint``: what the refusal of a
    matches file made with another matcher tells the user to do."""
    result = {}
    digest = {n: features_digest(feats[n]) for n in {n for pair in pairs for n in pair}}
    with open_matches(out / "matches.h5", identity, hint=hint) as f:
        for a, b in tqdm(pairs, desc="matches", unit="pair"):
            stamp = f"{digest[a]}:{digest[b]}"
            if not has_matches(f, a, b, stamp):
                m = np.asarray(matcher.match(feats[a], feats[b], sizes[a], sizes[b]), np.int64).reshape(-1, 2)
                write_matches(f, a, b, m, match_scores(feats[a], feats[b], m, metric), len(feats[a]), stamp)
            result[(a, b)] = read_matches(f, a, b)[0]
    return result
