"""Matches in an HDF5 file in hloc's layout, with the identity guard of the features file.

Layout (hloc's ``match_features``): one group per pair, ``<name0>/<name1>`` with ``/`` in a name replaced by ``-``,
holding ``matches0`` (int16 ``(N0,)``: the index in image 1 of each keypoint of image 0, -1 when unmatched) and
``matching_scores0`` (float16 ``(N0,)``, 0 when unmatched). The file attribute ``semavoid_identity`` records the
matcher and the features it matched; a group is complete only once fully written, so an interrupted run resumes,
and records a digest of the two images' features, so a pair whose images were extracted anew is matched again.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from ..errors import DataError
from ..features.h5 import open_features

__all__ = ["MAX_HLOC_KEYPOINTS", "pair_key", "open_matches", "write_matches", "read_matches", "has_matches"]

# hloc stores matches0 as int16: an image with more keypoints cannot be indexed
MAX_HLOC_KEYPOINTS = int(np.iinfo(np.int16).max)
_DONE = "semavoid_complete"
_FEATURES = "semavoid_features"
#: what a refused features or matches file of a map folder tells the user to do
OVERWRITE_HINT = "use another output folder, or map.overwrite=true to replace the map"


def pair_key(name0: str, name1: str) -> str:
    """hloc's ``names_to_pair``: the group path of a pair."""
    return "/".join((name0.replace("/", "-"), name1.replace("/", "-")))


def open_matches(path: str | Path, identity: str, *, overwrite: bool = False, hint: str = OVERWRITE_HINT) -> h5py.File:
    """Open (create, or append to) a matches file made with ``identity``; another identity is refused, ``hint``
    saying what to do instead."""
    return open_features(path, identity, overwrite=overwrite, hint=hint)


def write_matches(
    f: h5py.File, name0: str, name1: str, pairs: np.ndarray, scores: np.ndarray, n0: int, features: str = ""
) -> None:
    """Write the matches of one pair.

    Args:
        pairs: ``(M,2)`` indices ``(i0, i1)``.
        scores: ``(M,)`` a score per match (higher is better).
        n0: keypoints of image 0.
        features: a digest of the two images' features (:func:`has_matches` compares it).
    """
    if n0 > MAX_HLOC_KEYPOINTS:
        raise DataError(
            f"{name0} has {n0} keypoints; hloc's matches0 is int16 and indexes at most {MAX_HLOC_KEYPOINTS}: "
            "lower features.max_keypoints"
        )
    matches0 = np.full(n0, -1, np.int16)
    scores0 = np.zeros(n0, np.float16)
    matches0[pairs[:, 0]] = pairs[:, 1]
    scores0[pairs[:, 0]] = scores
    key = pair_key(name0, name1)
    if key in f:
        del f[key]
    g = f.create_group(key)
    g.create_dataset("matches0", data=matches0)
    g.create_dataset("matching_scores0", data=scores0)
    g.attrs[_FEATURES] = features
    g.attrs[_DONE] = True
    f.flush()


def has_matches(f: h5py.File, name0: str, name1: str, features: str = "") -> bool:
    """Whether the pair has a completely written group, of the features of digest ``features`` when given."""
    key = pair_key(name0, name1)
    if key not in f or not bool(f[key].attrs.get(_DONE, False)):
        return False
    return not features or f[key].attrs.get(_FEATURES, "") == features


def read_matches(f: h5py.File, name0: str, name1: str) -> tuple[np.ndarray, np.ndarray]:
    """``(M,2)`` int64 index pairs and ``(M,)`` float32 scores of one pair."""
    g = f[pair_key(name0, name1)]
    m0 = g["matches0"][()].astype(np.int64)
    valid = m0 > -1
    return np.stack([np.nonzero(valid)[0], m0[valid]], 1), g["matching_scores0"][()][valid].astype(np.float32)
