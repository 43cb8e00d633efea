"""Relative-pose benchmark: matches -> robust essential matrix (``benchmark.estimator``, default OpenCV's MAGSAC++)
-> pose error against ground truth.

The error of a pair is max(rotation error, translation-direction error) in degrees, a failed estimate counts as
infinitely wrong. ``acc@t`` is the fraction of pairs below ``t`` degrees (the paper's "mAA@t"), ``maa@t`` the IMC /
SuperGlue mean of the accuracies at 1..t degrees (:mod:`semavoid.eval.relpose.metrics`).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np

from ...errors import ConfigError
from ...io.images import file_source, load_rgb
from ..core.cache import FeatureCache
from ..core.registry import BenchmarkResult, register_benchmark
from ..geometry import Estimator, estimate_relative_pose, require_estimator
from ..matching.matchers import Matcher, MutualNNMatcher, image_size
from .metrics import relpose_metrics
from .pairs import PosePair, read_imc_pairs, read_pairs_file
from .pose_errors import accuracy_at, rotation_error_deg, translation_error_deg
from .trajectory import TrajectorySequence, read_sequences, read_trajectory_pairs

log = logging.getLogger("semavoid.eval")

__all__ = ["RelPoseConfig", "run_relpose", "read_relpose_pairs"]

FORMATS = ("imc", "pairs", "trajectory")


@dataclass
class RelPoseConfig:
    """``benchmark`` section of the relative-pose benchmark.

    Attributes:
        root: ``imc``: the folder of scene folders; ``trajectory``: the frame folder of one sequence.
        format: ``imc`` (IMC-2021 Phototourism), ``pairs`` (SuperGlue / LoFTR pairs file) or ``trajectory``
            (frame folder + TUM trajectory, e.g. Wild-SLAM).
        scenes: ``imc`` scenes to use (None = every scene folder).
        pairs_file: ``pairs``: the pairs text file.
        images: ``pairs``: the folder the pair names are relative to.
        trajectory: ``trajectory``: the TUM file (camera-to-world) of ``root``.
        sequences: ``trajectory``: several sequences in one run instead of ``root`` + ``trajectory``, each
            ``{root, trajectory, intrinsics (default: intrinsics), name}``.
        intrinsics: ``trajectory``: ``[fx, fy, cx, cy]`` pixels.
        gap: ``trajectory``: frame offset of a pair.
        min_baseline: ``trajectory``: minimum camera-centre distance of a pair (trajectory units).
        max_pairs: evaluate at most this many pairs, evenly spread over the list (None = all).
        estimator: the robust estimator (:mod:`semavoid.eval.geometry`): ``opencv`` (MAGSAC++, the default),
            ``poselib`` or ``pycolmap``.
        ransac_threshold: inlier threshold in pixels.
        ransac_confidence, ransac_max_iters: the estimator's confidence and iterations.
        thresholds: degrees at which ``acc@t`` (and, for integer ``t``, ``maa@t``) is reported.
        imc_pairs: ``covisible`` (the pairs of ``keys-th-0.1.npy``, as IMC-2021 scores) or ``all`` image pairs.
        max_keypoints: the budget of every feature method (2000 as the paper on Wild-SLAM; 8000 for IMC).
    """

    root: str = ""
    format: str = "imc"
    scenes: list[str] | None = None
    pairs_file: str = ""
    images: str = ""
    trajectory: str = ""
    sequences: list[TrajectorySequence] = field(default_factory=list)
    intrinsics: list[float] | None = None
    gap: int = 30
    min_baseline: float = 0.10
    max_pairs: int | None = None
    estimator: Estimator = Estimator.opencv
    ransac_threshold: float = 1.0
    ransac_confidence: float = 0.99999
    ransac_max_iters: int = 10000
    thresholds: list[float] = field(default_factory=lambda: [1.0, 5.0, 10.0])
    max_keypoints: int = 2000
    imc_pairs: str = "covisible"

    def __post_init__(self) -> None:
        self.estimator = require_estimator(self.estimator, "benchmark.estimator")


def _check(conf: RelPoseConfig) -> None:
    if conf.imc_pairs not in ("covisible", "all"):
        raise ConfigError(f"imc_pairs must be covisible or all, got {conf.imc_pairs!r}")
    if conf.format not in FORMATS:
        raise ConfigError(f"relpose format must be one of {FORMATS}, got {conf.format!r}")
    if conf.max_pairs is not None and conf.max_pairs < 1:
        raise ConfigError(f"max_pairs must be >= 1 or null, got {conf.max_pairs}")
    if conf.ransac_threshold <= 0 or not 0 < conf.ransac_confidence < 1 or conf.ransac_max_iters < 1:
        raise ConfigError(
            "need ransac_threshold > 0, 0 < ransac_confidence < 1 and ransac_max_iters >= 1, got "
            f"{conf.ransac_threshold}, {conf.ransac_confidence}, {conf.ransac_max_iters}"
        )
    if not conf.thresholds or any(t <= 0 for t in conf.thresholds):
        raise ConfigError(f"thresholds must be a non-empty list of positive degrees, got {conf.thresholds}")
    if conf.sequences and conf.format != "trajectory":
        raise ConfigError(f"benchmark.sequences is for format=trajectory, got format={conf.format!r}")
    if conf.sequences and (conf.root or conf.trajectory):
        raise ConfigError("give either benchmark.sequences or benchmark.root + benchmark.trajectory, not both")
    if conf.sequences:
        return
    needed = {"imc": ["root"], "pairs": ["pairs_file", "images"], "trajectory": ["root", "trajectory"]}[conf.format]
    unset = [k for k in needed if not getattr(conf, k)]
    if unset:
        alt = " (or benchmark.sequences=[{root: ..., trajectory: ...}, ...])" if conf.format == "trajectory" else ""
        raise ConfigError(f"relpose format {conf.format!r} needs {', '.join(unset)} to be set{alt}")


def read_relpose_pairs(conf: RelPoseConfig) -> list[PosePair]:
    """The pairs ``conf`` describes (all readers' checks apply), subsampled to ``max_pairs``."""
    _check(conf)
    if conf.format == "imc":
        scenes = list(conf.scenes) if conf.scenes is not None else None
        pairs = read_imc_pairs(conf.root, scenes, all_pairs=conf.imc_pairs == "all")
    elif conf.format == "pairs":
        pairs = read_pairs_file(conf.pairs_file, conf.images)
    else:
        intr = list(conf.intrinsics) if conf.intrinsics is not None else None
        if conf.sequences:
            pairs = read_sequences(conf.sequences, intr, conf.gap, conf.min_baseline)
        else:
            pairs = read_trajectory_pairs(conf.root, conf.trajectory, intr, conf.gap, conf.min_baseline)
    if conf.max_pairs is not None and len(pairs) > conf.max_pairs:
        # evenly spread rather than a prefix, so every scene / part of a trajectory stays represented
        keep = np.unique(np.linspace(0, len(pairs) - 1, conf.max_pairs).round().astype(int))
        pairs = [pairs[i] for i in keep]
    return pairs


def _evaluate_pair(cache: FeatureCache, pair: PosePair, matcher: Matcher, conf: RelPoseConfig) -> tuple[dict, bool]:
    """Match the features of one pair, estimate its pose and compare with the ground truth.

    Returns:
        the pair's row (``scene``, ``name0``, ``name1``, ``matches``, ``inliers``, ``err_R``, ``err_t``, ``err``:
        degrees, ``inf`` for a failed estimate) and whether the estimate failed.
    """
    f0 = cache.get(pair.name0, partial(load_rgb, pair.path0), {"source": file_source(pair.path0)})
    f1 = cache.get(pair.name1, partial(load_rgb, pair.path1), {"source": file_source(pair.path1)})
    matches = matcher.match(
        f0, f1, image_size(cache, pair.name0, pair.path0), image_size(cache, pair.name1, pair.path1)
    )
    est = estimate_relative_pose(
        f0.keypoints[matches[:, 0]],
        f1.keypoints[matches[:, 1]],
        pair.K0,
        pair.K1,
        conf.ransac_threshold,
        conf.ransac_confidence,
        conf.ransac_max_iters,
        conf.estimator,
    )
    if est is None:
        err_R = err_t = float("inf")
        inliers = 0
    else:
        R, t, mask = est
        err_R, err_t = rotation_error_deg(R, pair.R), translation_error_deg(t, pair.t)
        inliers = int(mask.sum())
    row = {
        "scene": pair.scene,
        "name0": pair.name0,
        "name1": pair.name1,
        "matches": len(matches),
        "inliers": inliers,
        "err_R": err_R,
        "err_t": err_t,
        "err": max(err_R, err_t),
        "failed": est is None,
    }
    return row, est is None


def _evaluate_pairs(
    cache: FeatureCache, pairs: list[PosePair], matcher: Matcher, conf: RelPoseConfig
) -> tuple[list[dict], int]:
    """The rows of every pair (see :func:`_evaluate_pair`), in order, and the number of failed estimates."""
    rows: list[dict] = []
    failed = 0
    start = time.monotonic()
    for i, pair in enumerate(pairs):
        row, fail = _evaluate_pair(cache, pair, matcher, conf)
        rows.append(row)
        failed += fail
        if (i + 1) % 50 == 0 or i + 1 == len(pairs):
            log.info("relpose: %d/%d pairs, %.1f s", i + 1, len(pairs), time.monotonic() - start)
    return rows, failed


@register_benchmark(
    "relpose",
    RelPoseConfig,
    x_label="threshold (deg)",
    lower_is_better=("mre", "mte"),
    table_keys=("acc@", "maa@", "mre", "mte"),
    matches=True,
)
def run_relpose(
    cache: FeatureCache, conf: RelPoseConfig, out_dir: Path, matcher: Matcher | None = None
) -> BenchmarkResult:
    """Relative-pose accuracy of the cached extractor's features on the pairs of ``conf``, matched by ``matcher``
    (default: mutual nearest neighbours, the paper's).

    Returns:
        metrics ``acc@<t>``, ``maa@<t>``, ``mre``, ``mte`` (median errors, degrees), ``pairs``, ``failed``; for IMC
        and trajectories also per scene / sequence (``acc@10/<scene>``...) and over all pairs (``.../pooled``), the
        keys without ``/`` being the mean over IMC scenes and the pooled value for trajectories; one row per pair;
        the curve ``accuracy`` over thresholds 1..10 degrees.
    """
    pairs = read_relpose_pairs(conf)
    matcher = matcher or MutualNNMatcher(cache.extractor.metric)
    log.info("relpose: %d pairs (%s), matcher %s", len(pairs), conf.format, matcher.label)
    rows, failed = _evaluate_pairs(cache, pairs, matcher, conf)
    grouped = conf.format in ("imc", "trajectory")
    headline = "scene_mean" if conf.format == "imc" else "pooled"
    metrics = relpose_metrics(rows, conf.thresholds, grouped=grouped, headline=headline)
    xs = [float(t) for t in range(1, 11)]
    curve = accuracy_at([r["err"] for r in rows], xs)
    info = {
        "format": conf.format,
        "pairs": len(rows),
        "failed": failed,
        "groups": sorted({r["scene"] for r in rows}) if grouped else [],
        "headline": {"scene_mean": "mean over scenes", "pooled": "all pairs pooled"}[headline],
        "definitions": {
            "acc@t": "fraction of pairs with max(rotation, translation) error < t degrees (the paper's mAA@t)",
            "maa@t": "mean of acc@1..acc@t (IMC 2021 / SuperGlue mAA)",
        },
        "matcher": matcher.label,
        "matcher_settings": matcher.identity(),
        "ransac": {
            "estimator": str(conf.estimator),
            "threshold_px": conf.ransac_threshold,
            "confidence": conf.ransac_confidence,
            "max_iters": conf.ransac_max_iters,
        },
    }
    return BenchmarkResult(metrics, rows, {"accuracy": (xs, [curve[x] for x in xs])}, info)
