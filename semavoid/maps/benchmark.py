"""``+benchmark=sfm``: map the same images with every compared method, several times, and compare the maps.

Features and matches are computed once per method; COLMAP's incremental mapper is not deterministic (its result
depends on the thread schedule even with a fixed seed), so each method is mapped ``runs`` times with seeds
``map.seed + r`` and the table gives the median of each statistic, with the range over runs beside the counts.
Registered through the ``semavoid.benchmarks`` entry point (``sfm = "semavoid.maps.benchmark"``).
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from ..errors import ConfigError
from ..eval.core.cache import FeatureCache
from ..eval.core.registry import BenchmarkResult, register_benchmark
from ..eval.matching.matchers import Matcher
from .build import MapInputs, MapOptions, prepare_map, reconstruct, write_summary
from .inversion import MapAttacker
from .scene import MultiViewConfig
from .sfm_inversion import INVERSION_KEYS, SfmInversionConfig, audit_run, map_attacker
from .sources import SOURCES, folder_inputs, synthetic_inputs, tum_inputs

log = logging.getLogger("semavoid.maps")

__all__ = ["SfmConfig", "run_sfm"]

# statistics of one map that the table compares (medians over runs); the counts also get their range
STATS = ("registered", "points3D", "track_length", "reprojection_error", "points_on_class", "points_mostly_on_class",
         "rotation_error_median", "position_error_median")  # fmt: skip
RANGED = ("registered", "points3D", "points_on_class")
# the inversion's columns (the probe's only with benchmark.inversion.yolo_weights)
INVERSION_COLUMNS = tuple(f"inversion_{k}" for k in (*INVERSION_KEYS[:2], "yolo_recall"))


@dataclass
class SfmConfig:
    """``benchmark`` section of ``+benchmark=sfm`` (conf/benchmark/sfm.yaml documents each key)."""

    source: str = "synthetic"
    root: str = ""
    seed: int = 0
    views: int = 24
    queries: int = 4
    height: int = 144
    width: int = 192
    supersample: int = 3
    trajectory: str = ""
    intrinsics: list[float] | None = None
    tum_step: int = 10
    classes: dict[str, int] = field(default_factory=lambda: {"person": 1, "car": 2})
    avoid: list[str] = field(default_factory=lambda: ["person"])
    max_keypoints: int = 512
    runs: int = 3
    thresholds: list[Any] = field(default_factory=lambda: [[0.25, 2.0], [0.5, 5.0], [5.0, 10.0]])
    map: MapOptions = field(default_factory=MapOptions)
    inversion: SfmInversionConfig = field(default_factory=SfmInversionConfig)

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise ConfigError(f"benchmark.source must be one of {list(SOURCES)}, got {self.source!r}")
        if self.source != "synthetic" and not self.root:
            raise ConfigError(f"benchmark.source={self.source} needs benchmark.root=<folder>")
        if self.runs < 1 or self.max_keypoints < 1:
            raise ConfigError(f"benchmark.runs and max_keypoints must be >= 1, got {self.runs}, {self.max_keypoints}")
        try:  # ints are fine on the command line: [[0.25, 2], ...]
            self.thresholds = [[float(p), float(r)] for p, r in self.thresholds]
        except (TypeError, ValueError):
            raise ConfigError(f"benchmark.thresholds: [position, rotation_deg] pairs, got {self.thresholds}") from None
        inv = self.inversion
        if inv.enabled and self.source == "synthetic" and not inv.train_roots and self.seed in inv.train_seeds:
            raise ConfigError(f"benchmark.inversion.train_seeds holds the audited courtyard {self.seed}: the attacker "
                              "trains on other scenes")  # fmt: skip


def _scene(conf: SfmConfig) -> MultiViewConfig:
    return MultiViewConfig(
        views=conf.views, queries=conf.queries, height=conf.height, width=conf.width, supersample=conf.supersample
    )


def _inputs(conf: SfmConfig, out_dir: Path) -> MapInputs:
    thresholds = [(float(p), float(r)) for p, r in conf.thresholds]
    if conf.source == "synthetic":
        return synthetic_inputs(out_dir / "scene", conf.seed, _scene(conf), thresholds, conf.avoid)
    if conf.source == "folder":
        return folder_inputs(Path(conf.root), conf.classes, conf.avoid, thresholds)
    return tum_inputs(Path(conf.root), conf.trajectory, conf.intrinsics, conf.tum_step, conf.queries, thresholds)


def _attack_scenes(conf: SfmConfig) -> dict[str, Callable[[Path], MapInputs]]:
    """The attacker's training scenes: the map folders ``train_roots``, else the courtyards ``train_seeds``
    (rendered like the audited one, without queries); none for a folder or TUM source without ``train_roots``."""
    thresholds = [(float(p), float(r)) for p, r in conf.thresholds]
    inv = conf.inversion
    if inv.train_roots:
        roots = {f"{i}-{Path(r).name}": Path(r) for i, r in enumerate(inv.train_roots)}
        return {n: lambda _, r=r: folder_inputs(r, conf.classes, conf.avoid, thresholds) for n, r in roots.items()}
    if conf.source != "synthetic":
        return {}
    scene = dataclasses.replace(_scene(conf), queries=0)
    return {f"courtyard{s}": lambda root, s=s: synthetic_inputs(root, s, scene, thresholds, conf.avoid)
            for s in inv.train_seeds}  # fmt: skip


def _attacker(conf: SfmConfig, matcher: Matcher, out_dir: Path) -> tuple[MapAttacker | None, str]:
    """The fixed attacker of ``conf.inversion``, or None and why there is none."""
    if not conf.inversion.enabled:
        return None, "disabled (benchmark.inversion.enabled=false)"
    scenes = _attack_scenes(conf)
    if not scenes:
        why = f"source={conf.source} has no training scenes: give benchmark.inversion.train_roots=[map folders]"
        log.warning("inversion skipped: %s", why)
        return None, why
    return map_attacker(conf.inversion, scenes, conf.max_keypoints, matcher, conf.map, out_dir), ""


# what the refusal of a method folder's matches.h5 made with another matcher tells the user to do
_HINT = "use another output directory, or benchmark.map.overwrite=true to match again"


def _scalars(summary: dict[str, Any]) -> dict[str, float]:
    return {k: float(v) for k, v in summary.items() if isinstance(v, int | float) and not isinstance(v, bool)}


def _aggregate(runs: list[dict[str, float]]) -> dict[str, Any]:
    """Median of every statistic over runs (a failed run counts with its zeros), ``<key>/min`` and ``/max``, and a
    ``<key>_range`` text for the counts of :data:`RANGED`."""
    keys = [k for k in dict.fromkeys(k for r in runs for k in r) if k != "seed"]
    metrics: dict[str, Any] = {}
    for k in keys:
        vals = np.array([r.get(k, np.nan) for r in runs], float)
        if np.isnan(vals).all():
            continue
        metrics[k] = float(np.nanmedian(vals))
        metrics[f"{k}/min"], metrics[f"{k}/max"] = float(np.nanmin(vals)), float(np.nanmax(vals))
        if k in RANGED and len(runs) > 1:
            metrics[f"{k}_range"] = f"{np.nanmin(vals):g}–{np.nanmax(vals):g}"
    return metrics


@register_benchmark(
    "sfm",
    SfmConfig,
    x_label="run",
    lower_is_better=(
        "reprojection_error",
        "points_on_class",
        "points_mostly_on_class",
        "observations_on_class",
        "rotation_error",
        "position_error",
    ),  # fmt: skip
    table_keys=STATS + ("pose@", "localized", "localization@") + INVERSION_COLUMNS,
    matches=True,
)
def run_sfm(cache: FeatureCache, conf: SfmConfig, out_dir: Path, matcher: Matcher) -> BenchmarkResult:
    """Map the source's images ``conf.runs`` times with the cached features and ``matcher``; medians and ranges of
    the map statistics (:mod:`semavoid.maps.stats`), one row per run, each run's model in ``out_dir/run<r>/``."""
    inputs = _inputs(conf, out_dir)
    method = getattr(cache.extractor, "method", None)
    if conf.map.overwrite:  # the features are the cache's (cache=overwrite); the matches are this benchmark's
        (out_dir / "matches.h5").unlink(missing_ok=True)
    prep = prepare_map(inputs, cache, matcher, out_dir, conf.map, metric=getattr(method, "metric", "l2"), hint=_HINT)
    detector = conf.inversion.detector() if conf.inversion.enabled else None  # a missing model fails before training
    attacker, skipped_inversion = _attacker(conf, matcher, out_dir)
    rows, summaries = [], []
    for r in tqdm(range(conf.runs), desc="mapping", unit="run"):
        run_dir = out_dir / f"run{r}"
        rec, summary = reconstruct(prep, conf.map, run_dir, conf.map.seed + r)
        if attacker is not None and rec is not None:
            try:
                summary.update(audit_run(attacker, rec, prep.features, inputs, detector))
            except ConfigError as exc:  # e.g. another descriptor than the attacker's: this method is not audited
                log.warning("inversion skipped: %s", exc)
                attacker, skipped_inversion = None, str(exc)
        write_summary(run_dir, summary)
        summaries.append(summary)
        rows.append({"run": r, **_scalars(summary)})
    metrics = _aggregate([_scalars(s) for s in summaries])
    info = {
        "source": conf.source,
        "images": len(prep.names),
        "queries": len(inputs.queries),
        "runs": conf.runs,
        "skipped": prep.skipped,
        "failures": [s["failure"] for s in summaries if "failure" in s],
        "unregistered": [s["unregistered"] for s in summaries],
        "inversion": skipped_inversion or {"attack_views": attacker.views, "steps": attacker.options.steps},
    }
    return BenchmarkResult(metrics, rows, {}, info)
