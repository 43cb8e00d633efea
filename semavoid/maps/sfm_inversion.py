"""The inversion figures of ``+benchmark=sfm`` (``benchmark.inversion``): the paper's fixed attacker, on maps.

One attacker is trained on the maps of *other* scenes made with ``attacker_features`` (the paper trains InvSfM on
DeDoDe's features; here the demo teacher by default): courtyards ``train_seeds`` for the synthetic source, or the
map folders ``train_roots`` for any source. Every run's map of every compared method is then reconstructed by it
(:func:`~semavoid.maps.inversion.audit_maps`). The attacker's maps and checkpoint are kept in
``<first method's folder>/attacker/``, where a rerun finds them; the compared methods of one process share it.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from ..errors import ConfigError, DataError
from ..eval.core.cache import FeatureCache
from ..eval.matching.matchers import Matcher, build_matcher
from ..features import PlainExtractor, build_features
from ..privacy.fixed_attacker import features_spec
from ..privacy.probes import YoloPersons, check_probes
from .build import MapInputs, MapOptions, prepare_map, reconstruct
from .inversion import InversionOptions, MapAttacker, audit_maps, map_views, train_map_attacker

log = logging.getLogger("semavoid.maps")

__all__ = ["SfmInversionConfig", "INVERSION_KEYS", "PROBE_KEYS", "map_attacker", "audit_run", "reset"]

# the figures of one audited map, kept as ``inversion_<key>`` (the table shows the first two and the probe's
# recall: the rest is context); the probe's only with ``yolo_weights``
INVERSION_KEYS = ("error_ratio", "mae_in", "mae_out", "ssim_in", "ssim_out", "points_in_mask")
PROBE_KEYS = ("yolo_recall", "yolo_precision", "yolo_recall_original", "yolo_precision_original")

# one attacker per setting in this process, and one person probe per model: the compared methods of one run share them
_TRAINED: dict[str, MapAttacker] = {}
_DETECTORS: dict[tuple, YoloPersons] = {}


@dataclass
class SfmInversionConfig(InversionOptions):
    """``benchmark.inversion`` of ``+benchmark=sfm``: the attack (:class:`~semavoid.maps.inversion.InversionOptions`,
    here with the points' colours, 72x96 views and 600 steps) and what it trains on.

    Attributes:
        enabled: audit every map (false: the table has no inversion columns).
        attacker_features: the feature method of the attacker's training maps (a ``conf/features`` name or a
            ``.yaml``), merged with ``attacker_overrides``.
        train_seeds: the courtyards the attacker trains on (``source=synthetic``; never the audited ``seed``).
        train_roots: map folders the attacker trains on instead (any source; required for ``folder`` and ``tum``).
        yolo_weights: an ultralytics detection model (e.g. ``yolov8x.pt``, the paper's probe): person precision and
            recall on the reconstructions and the originals (:func:`~semavoid.maps.inversion.audit_maps`), with
            ``yolo_confidence``, ``yolo_device`` and ``cpu_nms_fallback`` as the privacy benchmark's.
    """

    enabled: bool = True
    attacker_features: str = "demo_teacher"
    attacker_overrides: dict[str, Any] | None = None
    train_seeds: list[int] = field(default_factory=lambda: [1, 2, 3, 4])
    train_roots: list[str] = field(default_factory=list)
    colour: bool = True
    size: list[int] | None = field(default_factory=lambda: [72, 96])
    steps: int = 600
    yolo_weights: str = ""
    yolo_confidence: float = 0.25
    yolo_device: str = "cpu"
    cpu_nms_fallback: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.enabled and not (self.train_seeds or self.train_roots):
            raise ConfigError("benchmark.inversion needs train_seeds or train_roots (or enabled=false)")
        if self.enabled and self.yolo_weights:
            check_probes(["yolo"], self.yolo_weights)

    def detector(self) -> YoloPersons | None:
        """The person probe of ``yolo_weights`` (None without), loaded once per process for all compared methods."""
        if not self.yolo_weights:
            return None
        key = (self.yolo_weights, self.yolo_confidence, self.cpu_nms_fallback, self.yolo_device)
        if key not in _DETECTORS:
            _DETECTORS[key] = YoloPersons(*key)
        return _DETECTORS[key]

    def options(self) -> InversionOptions:
        """The attack's own options."""
        return InversionOptions(**{f.name: getattr(self, f.name) for f in dataclasses.fields(InversionOptions)})


# what the refusal of an attacker's features or matches made with other settings tells the user to do
_HINT = "use another output directory for the benchmark (its attacker's maps are kept in <first method>/attacker/)"


def _features(inv: SfmInversionConfig, max_keypoints: int) -> tuple[PlainExtractor, dict[str, Any]]:
    spec = features_spec(inv.attacker_features, inv.attacker_overrides, max_keypoints)
    return PlainExtractor(build_features(spec)), spec


def map_attacker(
    inv: SfmInversionConfig,
    scenes: Mapping[str, Callable[[Path], MapInputs]],
    max_keypoints: int,
    matcher: Matcher,
    opts: MapOptions,
    out_dir: Path,
) -> MapAttacker:
    """The attacker of ``inv``, trained once per process and setting on one map per training scene.

    Args:
        inv: the attack and its feature method.
        scenes: name -> a function giving the scene's :class:`MapInputs` (it may write them into the folder it
            gets, as the synthetic courtyards are rendered).
        max_keypoints: the budget of the attacker's features (the benchmark's).
        matcher: the benchmark's matcher; the same one (:attr:`Matcher.config`) is built for the attacker's method.
        opts: how the maps are made; out_dir: where the attacker's maps and checkpoint go (``out_dir/attacker``).

    Raises:
        DataError: no training scene gave a map.
    """
    extractor, spec = _features(inv, max_keypoints)
    own_matcher = build_matcher(matcher.config, extractor.method, spec)
    memo = json.dumps({"attack": dataclasses.asdict(inv.options()), "features": extractor.identity(),
                       "scenes": sorted(scenes), "matcher": own_matcher.identity(), "map": dataclasses.asdict(opts),
                       "k": max_keypoints}, sort_keys=True, default=str)  # fmt: skip
    if memo in _TRAINED:
        return _TRAINED[memo]
    root, maps = out_dir / "attacker", []
    for name, make in tqdm(scenes.items(), desc="attacker maps", unit="scene"):
        folder = root / name
        inputs = make(folder / "scene")
        with FeatureCache(folder / "features.h5", extractor, hint=_HINT) as cache:
            prep = prepare_map(inputs, cache, own_matcher, folder, opts, metric=extractor.method.metric, hint=_HINT)
        rec, summary = reconstruct(prep, opts, folder, opts.seed)
        if rec is None:
            log.warning("inversion: the attacker's scene %s gave no map (%s); skipped", name, summary["failure"])
            continue
        maps.append(map_views(rec, prep.features, inputs.image_dir, inputs.masks))
    if not maps:
        raise DataError(f"inversion: none of the attacker's {len(scenes)} training scenes gave a map")
    log.info("inversion: training the attacker on %d maps of %s features (%d steps)", len(maps),
             inv.attacker_features, inv.steps)  # fmt: skip
    _TRAINED[memo] = train_map_attacker(maps, inv.options(), root / "attack.ckpt")
    return _TRAINED[memo]


def audit_run(
    attacker: MapAttacker, rec: Any, features: Mapping, inputs: MapInputs, detector: YoloPersons | None = None
) -> dict[str, float]:
    """The ``inversion_<key>`` figures (:data:`INVERSION_KEYS`, and :data:`PROBE_KEYS` with a ``detector``) of one
    map, ``rec`` made from ``features``."""
    views = map_views(rec, features, inputs.image_dir, inputs.masks)
    result = audit_maps(attacker, {"map": views}, detector)["map"]
    return {f"inversion_{k}": float(result[k]) for k in (*INVERSION_KEYS, *PROBE_KEYS) if k in result}


def reset() -> None:
    """Forget the attackers trained and the probes loaded in this process (the checkpoints stay on disk)."""
    _TRAINED.clear()
    _DETECTORS.clear()
