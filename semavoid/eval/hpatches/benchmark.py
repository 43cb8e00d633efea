"""The ``hpatches`` benchmark: MMA and MHA on HPatches sequences (protocol in :mod:`semavoid.eval.hpatches.metrics`).

Keypoints are read as every feature method reports them, pixel centres at integers, and ``H_1_k`` is applied to them
unchanged (:data:`~semavoid.eval.hpatches.metrics.PIXEL_CONVENTION`, written to ``info.json``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import ConfigError, DataError, MissingResourceError
from ...io.images import file_source, load_rgb
from ..core.cache import FeatureCache
from ..core.registry import BenchmarkResult, register_benchmark
from ..geometry import Estimator, estimate_homography, require_estimator
from ..matching.matchers import Matcher, MutualNNMatcher, image_size
from .metrics import PIXEL_CONVENTION, corner_error, match_accuracy, reprojection_errors
from .sequences import HPATCHES_SEQUENCES, SEQUENCE_SETS

log = logging.getLogger("semavoid.eval")

__all__ = ["HPatchesConfig", "run_hpatches", "read_homography"]

CURVE_THRESHOLDS = list(range(1, 11))


@dataclass
class HPatchesConfig:
    """``benchmark`` section of the HPatches benchmark.

    Attributes:
        root: the ``hpatches-sequences-release`` folder.
        sequences: ``all`` (every sequence folder under ``root``: the paper's 116 with the full release),
            ``d2net108`` (those folders less the 8 high-resolution sequences D2-Net removes) or a list of names.
        exclude: names dropped from ``all`` / ``d2net108``.
        thresholds: pixels at which ``mma@t`` and ``mha@t`` are reported.
        estimator: the robust estimator of the homography (:mod:`semavoid.eval.geometry`): ``opencv``
            (``cv2.findHomography(method=USAC_MAGSAC)``, the default), ``poselib`` or ``pycolmap``.
        magsac_threshold, magsac_confidence, magsac_max_iters: its reprojection threshold (pixels), confidence and
            iterations (named after MAGSAC, the default's; every estimator reads them).
        max_keypoints: the budget of every feature method.
    """

    root: str = ""
    sequences: Any = "all"
    exclude: list[str] = field(default_factory=list)
    thresholds: list[float] = field(default_factory=lambda: [1.0, 3.0, 5.0])
    estimator: Estimator = Estimator.opencv
    magsac_threshold: float = 3.0
    magsac_confidence: float = 0.9999
    magsac_max_iters: int = 10000
    max_keypoints: int = 5000

    def __post_init__(self) -> None:
        self.estimator = require_estimator(self.estimator, "benchmark.estimator")


def read_homography(path: Path) -> np.ndarray:
    """A ``(3,3)`` homography from HPatches' whitespace-separated text file."""
    try:
        H = np.loadtxt(path, dtype=np.float64)
    except (OSError, ValueError) as exc:
        raise DataError(f"cannot read the homography {path}: {exc}") from None
    if H.shape != (3, 3):
        raise DataError(f"{path} holds a {H.shape} array, expected a 3x3 homography")
    return H


def _sequences(conf: HPatchesConfig) -> list[str]:
    root = Path(conf.root)
    if not conf.root or not root.is_dir():
        raise MissingResourceError(
            f"HPatches not found at benchmark.root={conf.root!r}. Download "
            "http://icvl.ee.ic.ac.uk/vbalnt/hpatches/hpatches-sequences-release.tar.gz, extract it and pass "
            "benchmark.root=<...>/hpatches-sequences-release"
        )
    choice = "all" if conf.sequences is None else conf.sequences
    if isinstance(choice, str):
        if choice not in SEQUENCE_SETS:
            raise ConfigError(
                f"benchmark.sequences must be one of {sorted(SEQUENCE_SETS)} or a list of names, got {choice!r}"
            )
        dropped, full = SEQUENCE_SETS[choice]
        skip = set(dropped) | set(conf.exclude)
        seqs = sorted(p.name for p in root.iterdir() if p.is_dir() and p.name not in skip)
        missing = sorted(set(HPATCHES_SEQUENCES) - set(seqs) - skip)
        if missing:  # a partial download is evaluated as it is; the warning tells it apart from the paper's table
            log.warning(
                "hpatches: %d sequences (%s; the full release gives %d); %d of the release are missing, e.g. %s",
                len(seqs), choice, full, len(missing), missing[:3],
            )  # fmt: skip
    else:
        seqs = list(choice)
        missing = [s for s in seqs if not (root / s).is_dir()]
        if missing:
            raise MissingResourceError(
                f"{len(missing)} of {len(seqs)} listed HPatches sequences are missing under {root} "
                f"(e.g. {missing[:3]}); download the full release, or set benchmark.sequences=all to evaluate the "
                "folders present"
            )
    if not seqs:
        raise DataError(f"no sequence folders under {root}")
    return seqs


def _image(root: Path, seq: str, idx: int) -> Path:
    for ext in ("ppm", "png", "jpg"):
        if (p := root / seq / f"{idx}.{ext}").is_file():
            return p
    raise MissingResourceError(f"HPatches image {root / seq}/{idx}.ppm is missing")


@register_benchmark("hpatches", HPatchesConfig, x_label="threshold (px)", table_keys=("mma@", "mha@"), matches=True)
def run_hpatches(
    cache: FeatureCache, conf: HPatchesConfig, out_dir: Path, matcher: Matcher | None = None
) -> BenchmarkResult:
    """MMA/MHA over pairs (1, k), k = 2..6, of every sequence; ``mma@t``, ``mha@t`` and per subset ``.../i|v``.

    ``matcher``: what matches each pair (default: mutual nearest neighbours, the paper's).
    """
    if not conf.thresholds or min(conf.thresholds) <= 0:
        raise ConfigError(f"benchmark.thresholds must be positive pixel values, got {conf.thresholds}")
    root = Path(conf.root)
    seqs = _sequences(conf)
    matcher = matcher or MutualNNMatcher(cache.extractor.metric)
    rows, acc_curves, corner = [], [], []
    for seq in seqs:
        p0 = _image(root, seq, 1)
        f0 = cache.get(f"{seq}/{p0.name}", lambda p=p0: load_rgb(p), {"source": file_source(p0)})
        w, h = image_size(cache, f"{seq}/{p0.name}", p0)
        for k in range(2, 7):
            pk = _image(root, seq, k)
            fk = cache.get(f"{seq}/{pk.name}", lambda p=pk: load_rgb(p), {"source": file_source(pk)})
            H = read_homography(root / seq / f"H_1_{k}")
            m = matcher.match(f0, fk, (w, h), image_size(cache, f"{seq}/{pk.name}", pk))
            kp0, kpk = f0.keypoints[m[:, 0]], fk.keypoints[m[:, 1]]
            acc = match_accuracy(reprojection_errors(kp0, kpk, H), CURVE_THRESHOLDS + list(conf.thresholds))
            H_est = estimate_homography(
                kp0,
                kpk,
                threshold=conf.magsac_threshold,
                confidence=conf.magsac_confidence,
                max_iters=conf.magsac_max_iters,
                estimator=conf.estimator,
            )
            err = corner_error(H_est, H, w, h)
            acc_curves.append(acc)
            corner.append(err)
            rows.append(
                {"sequence": seq, "pair": f"1-{k}", "keypoints0": len(f0), "keypoints1": len(fk), "matches": len(m)}
                | {f"mma@{t:g}": acc[float(t)] for t in conf.thresholds}
                | {"corner_error": err}
            )
        log.info("hpatches %s: %d pairs done", seq, 5)
    subset = np.array([r["sequence"][:2] for r in rows])
    corner_arr = np.array(corner)
    metrics: dict[str, float] = {}
    for name, sel in (("", np.ones(len(rows), bool)), ("/i", subset == "i_"), ("/v", subset == "v_")):
        if not sel.any():
            continue
        for t in conf.thresholds:
            metrics[f"mma@{t:g}{name}"] = float(np.mean([a[float(t)] for a, s in zip(acc_curves, sel) if s]))
            metrics[f"mha@{t:g}{name}"] = float(np.mean(corner_arr[sel] <= t))
    metrics["pairs"] = float(len(rows))
    metrics["matches_mean"] = float(np.mean([r["matches"] for r in rows]))
    curves = {
        "mma": (CURVE_THRESHOLDS, [float(np.mean([a[float(t)] for a in acc_curves])) for t in CURVE_THRESHOLDS]),
        "mha": (CURVE_THRESHOLDS, [float(np.mean(corner_arr <= t)) for t in CURVE_THRESHOLDS]),
    }
    selection = conf.sequences if isinstance(conf.sequences, str) or conf.sequences is None else "list"
    info = {"sequences": len(seqs), "sequence_set": selection or "all", "pixel_convention": PIXEL_CONVENTION}
    info["estimator"] = str(conf.estimator)
    info |= {"matcher": matcher.label, "matcher_settings": matcher.identity()}
    return BenchmarkResult(metrics, rows, curves, info)
