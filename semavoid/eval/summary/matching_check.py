"""The summary's matching check: do a distilled student's own descriptors still match as the teacher's do?

A download-free HPatches-layout set is written from scikit-image photos under random homographies
(:func:`~semavoid.eval.hpatches.synthetic.write_homography_sequences`), and every detector is measured on it by the
``hpatches`` benchmark (:func:`~semavoid.eval.hpatches.benchmark.run_hpatches`: mutual-nearest-neighbour matches of the
detector's own descriptors, MMA and MHA), alone and against the teacher's features on each sequence's first image
(:class:`AgainstReference`): a student can match well with itself and no longer with what its teacher built.

The benchmark and the photo set's writer are imported when the check runs (``summary.matching`` set), not with
this module: a training run without the check loads no benchmark.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ...config import MatchingCheckConfig
from ...detectors.base import Detector
from ...errors import ConfigError, MissingResourceError
from ...features import FeatureMethod, Features, PlainExtractor
from ...features.dense import DetectorFeatures
from ...identity import Identified
from ...utils import require
from ..core.cache import FeatureCache

log = logging.getLogger("semavoid")

__all__ = [
    "AgainstReference",
    "PHOTOS",
    "skimage_photo",
    "write_photo_sequences",
    "matching_figures",
    "matching_summary",
    "format_matching",
]


# photos that scikit-image ships in its wheel (the others of skimage.data are downloaded on first use)
PHOTOS = (
    "astronaut", "brick", "camera", "cat", "chelsea", "clock", "coffee", "coins", "colorwheel", "grass", "gravel",
    "hubble_deep_field", "immunohistochemistry", "logo", "moon", "page", "rocket", "stereo_motorcycle", "text",
)  # fmt: skip


def skimage_photo(name: str) -> np.ndarray:
    """``skimage.data.<name>()`` (one of :data:`PHOTOS`) as ``(H,W,3)`` uint8 RGB (grey repeated, alpha dropped).

    Raises:
        ConfigError: not one of :data:`PHOTOS`. MissingResourceError: scikit-image is not installed, or this version
            does not ship the photo.
    """
    if name not in PHOTOS:
        raise ConfigError(f"summary.matching.photos: {name!r} is not a photo of skimage.data; choose from {PHOTOS}")
    data = require("skimage.data", "summary.matching (summary.matching=null leaves the matching figures out)")
    try:
        photo = getattr(data, name)()
    except ImportError as exc:  # a photo this version would download (it asks for pooch)
        raise MissingResourceError(
            f"summary.matching needs scikit-image's photo {name!r} ({exc.__class__.__name__}: {str(exc)[:80]}): "
            "pip install pooch, or summary.matching=null to leave the matching figures out"
        ) from None
    photo = np.asarray(photo[0] if isinstance(photo, tuple) else photo)  # stereo pairs: the left image
    photo = photo.astype(np.uint8) * 255 if photo.dtype == bool else photo.astype(np.uint8)
    return np.ascontiguousarray(np.repeat(photo[..., None], 3, 2) if photo.ndim == 2 else photo[..., :3])


def write_photo_sequences(root: str | Path, conf: MatchingCheckConfig) -> list[str]:
    """Write one viewpoint sequence ``v_<photo>`` per photo of ``conf`` under ``root``; return their names."""
    from ..hpatches.synthetic import write_homography_sequences

    photos = {f"v_{name}": skimage_photo(name) for name in conf.photos}
    if not photos:
        raise ConfigError("summary.matching.photos is empty: name at least one skimage.data photo")
    return write_homography_sequences(root, photos, seed=conf.seed, size=tuple(conf.size), strength=conf.strength)


class AgainstReference(Identified):
    """An extractor for the ``hpatches`` benchmark: ``reference``'s features on image 1 of every sequence (the map
    a deployed model built), ``query``'s on images 2..6, so MMA and MHA measure whether ``query``'s descriptors
    still match ``reference``'s (hloc-style image names ``<sequence>/1.ppm``)."""

    def __init__(self, reference: FeatureMethod, query: FeatureMethod):
        self.reference, self.query = reference, query
        self.max_keypoints, self.metric = query.max_keypoints, query.metric

    def __call__(self, image: np.ndarray, record: Mapping[str, Any]) -> Features:
        """Features of ``image`` (``(H,W,3)`` uint8) by the reference (image 1) or the query (any other)."""
        return (self.reference if Path(str(record["name"])).stem == "1" else self.query).extract(image)


def _hpatches(
    extractor: Any, root: str | Path, sequences: list[str], conf: MatchingCheckConfig, prefix: str
) -> dict[str, float]:
    """``{<prefix>_mma@t, <prefix>_mha@t}`` of ``extractor`` on ``sequences`` of ``root`` (the ``hpatches``
    benchmark)."""
    from ..hpatches.benchmark import HPatchesConfig, run_hpatches

    bench = HPatchesConfig(
        root=str(root), sequences=list(sequences), thresholds=list(conf.thresholds), max_keypoints=conf.max_keypoints
    )
    with FeatureCache(None, extractor) as cache:  # nothing to reuse: the weights just changed
        metrics = run_hpatches(cache, bench, Path(bench.root)).metrics
    return {
        f"{prefix}_{m}@{t:g}": round(float(metrics[f"{m}@{t:g}"]), 6) for t in conf.thresholds for m in ("mma", "mha")
    }


def matching_figures(
    detectors: Mapping[str, Detector],
    root: str | Path,
    sequences: list[str],
    conf: MatchingCheckConfig,
    device: str | torch.device = "cpu",
    reference: str | None = None,
) -> dict[str, float]:
    """``{<role>_mma@t, <role>_mha@t}`` of each detector (with descriptors of its own) on ``sequences`` of ``root``;
    with ``reference``, also ``<role>_cross_mma@t`` / ``<role>_cross_mha@t`` of every other role: image 1 described
    by the reference detector, the others by that role's (:class:`AgainstReference`).

    Args:
        detectors: role (e.g. ``teacher``, ``student``) -> detector with ``descriptor_dim > 0``.
        root: an HPatches-layout folder (:func:`write_photo_sequences`).
        sequences: the sequence folders to measure.
        conf: keypoint budget, NMS and thresholds.
        device: where the detectors run.
        reference: the role whose features the others are also matched against (e.g. ``teacher``).
    """
    methods = {
        role: DetectorFeatures(det, {"name": "own"}, max_keypoints=conf.max_keypoints, nms=conf.nms, device=str(device))
        for role, det in detectors.items()
    }
    out: dict[str, float] = {}
    for role, method in methods.items():
        out |= _hpatches(PlainExtractor(method), root, sequences, conf, role)
        if reference is not None and role != reference:
            against = AgainstReference(methods[reference], method)
            out |= _hpatches(against, root, sequences, conf, f"{role}_cross")
    return out


def matching_summary(
    out_dir: str | Path,
    teacher: Detector,
    student: Detector,
    conf: MatchingCheckConfig,
    device: str | torch.device = "cpu",
) -> dict[str, float]:
    """Write the photo set into ``out_dir/matching_photos`` and return the teacher's and the student's figures
    for ``summary.json``: ``teacher_mma@t``, ``teacher_mha@t``, ``student_mma@t``, ``student_mha@t`` (each with its
    own features) and ``student_cross_mma@t``, ``student_cross_mha@t`` (the student's features matched against the
    teacher's on each sequence's image 1: does the student still work with what the teacher built?)."""
    root = Path(out_dir) / "matching_photos"
    sequences = write_photo_sequences(root, conf)
    log.info("matching check on %d photo sequences in %s", len(sequences), root)
    return matching_figures({"teacher": teacher, "student": student}, root, sequences, conf, device, "teacher")


def format_matching(summary: Mapping[str, Any], roles: tuple[str, ...] = ("teacher", "student")) -> str:
    """One line per role with its ``mma@t`` / ``mha@t`` (and ``cross_*``) figures of ``summary`` ("" if none)."""
    lines = []
    for role in roles:
        keys = tuple(f"{role}_{m}@" for m in ("mma", "mha", "cross_mma", "cross_mha"))
        figures = {k.removeprefix(f"{role}_"): v for k, v in summary.items() if k.startswith(keys)}
        if figures:
            lines.append(f"  {role:<8}: " + ", ".join(f"{k} {100 * v:.1f}%" for k, v in figures.items()))
    head = "matching (own descriptors, mutual NN; cross: against the teacher's on image 1):\n"
    return head + "\n".join(lines) if lines else ""
