"""Map inversion, InvSfM's threat model (Pittaluga et al., CVPR 2019): an attacker holding a map reconstructs its views.

Each view of a map becomes the sparse feature image of its visible 3D points (:mod:`semavoid.maps.projection`). The
attacker is the privacy benchmark's U-Net (:func:`semavoid.privacy.attack.train_attack`), trained on the views of
maps of *other* scenes (:func:`train_map_attacker`), then applied to the audited maps (:func:`audit_maps`); its error
inside the class masks vs elsewhere says how much of the class a map gives away. :func:`invert_maps` does both.

Descriptor per point: InvSfM's maps keep one descriptor per 3D point, so ``mean`` (the default) stores the
L2-normalised mean of the track's descriptors; ``observation`` gives each view its own keypoint's descriptor where
it observes the point (a map that keeps every observation), the mean elsewhere. Colour: COLMAP's maps also store
each point's RGB (``points3D.bin``), which InvSfM's strongest attacker reads beside the descriptor; ``colour=True``
appends it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..errors import ConfigError, DataError
from ..privacy.attack import train_attack
from ..privacy.config import AttackConfig
from ..privacy.inversion import AttackSample, InversionModule, SparseFeatureDataset
from ..privacy.metrics import feature_leakage, masked_fidelity
from ..privacy.probes import person_detection_probe
from .descriptors import MODES, point_descriptors, with_colour
from .projection import VISIBILITY, MapViews, map_sparse_input, map_view_features, map_views, read_map, view_samples

__all__ = [
    "InversionOptions", "MapAttacker", "MapViews", "map_views", "read_map", "point_descriptors", "with_colour",
    "map_view_features", "map_sparse_input", "train_map_attacker", "audit_maps", "invert_maps", "invert_map",
]  # fmt: skip

# a person detector: (H,W,3) uint8 RGB -> (K,4) x0,y0,x1,y1 boxes (YoloPersons)
PersonDetector = Callable[[np.ndarray], np.ndarray]
PER_VIEW = ("mae_in", "mae_out", "psnr_in", "psnr_out", "ssim_in", "ssim_out", "error_ratio")


@dataclass
class InversionOptions:
    """What the attacker reads of each view and how it trains.

    Attributes:
        mode, visibility, max_points: the points and descriptors of each view (:func:`point_descriptors`,
            :func:`map_view_features`): ``mean`` | ``observation``, ``observed`` | ``in_view``, None = all.
        colour: also give the attacker each point's RGB colour (:func:`with_colour`), as COLMAP stores it.
        size: ``[H, W]`` every view is inverted at (None: the views' own size); sides multiple of ``2**depth``.
        steps, batch_size, lr, base_channels, depth, seed: the attacker's training (AdamW, L1 at every scale).
    """

    mode: str = "mean"
    visibility: str = "observed"
    max_points: int | None = None
    colour: bool = False
    size: list[int] | None = None
    steps: int = 200
    batch_size: int = 4
    lr: float = 2e-3
    base_channels: int = 16
    depth: int = 3
    seed: int = 0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ConfigError(f"inversion mode must be one of {list(MODES)}, got {self.mode!r}")
        if self.visibility not in VISIBILITY:
            raise ConfigError(f"inversion visibility must be one of {list(VISIBILITY)}, got {self.visibility!r}")
        if min(self.steps, self.batch_size, self.base_channels, self.depth) < 1 or self.lr <= 0:
            raise ConfigError("inversion steps, batch_size, base_channels and depth must be >= 1 and lr > 0")
        if self.size is not None:
            if len(self.size) != 2 or min(self.size) < 1 or any(int(v) % 2**self.depth for v in self.size):
                raise ConfigError(f"inversion size: [H, W], the attacker's U-Net (depth {self.depth}) needs sides "
                                  f"multiple of {2**self.depth}, got {list(self.size)}")  # fmt: skip
            self.size = [int(v) for v in self.size]

    def samples(self, views: MapViews) -> list[AttackSample]:
        """One attack sample per view of the map (:func:`~semavoid.maps.projection.view_samples`)."""
        size = tuple(self.size) if self.size is not None else None
        return view_samples(views, self.mode, size, self.visibility, self.max_points, self.colour)


@dataclass
class MapAttacker:
    """A trained map attacker: the U-Net, the descriptor scale of its training views (applied unchanged to the
    audited ones), its input channels and view size, the options it was trained with and the digests of its
    training images (an audited image among them is refused)."""

    model: InversionModule
    scale: float
    channels: int
    size: tuple[int, int]
    options: InversionOptions
    views: int
    digests: frozenset[str]


def _digest(s: AttackSample) -> str:
    return hashlib.sha1(np.ascontiguousarray(s.image).tobytes()).hexdigest()


def _one_size(samples: Sequence[AttackSample], depth: int) -> tuple[int, int]:
    """The single view size of ``samples``, which the U-Net must take."""
    shapes = {s.image.shape[:2] for s in samples}
    if len(shapes) > 1:
        raise ConfigError(f"the views have several sizes {sorted(shapes)}: give size=(H, W)")
    h, w = shapes.pop()
    if h % 2**depth or w % 2**depth:
        raise ConfigError(f"the attacker's U-Net (depth {depth}) needs sides multiple of {2**depth}, got {h}x{w}")
    return h, w


def train_map_attacker(
    attack_maps: Sequence[MapViews], options: InversionOptions | None = None, ckpt: str | Path | None = None
) -> MapAttacker:
    """Train the privacy benchmark's attacker on the views of ``attack_maps`` (maps of other scenes than the audited).

    Args:
        attack_maps: the training maps.
        options: :class:`InversionOptions` (None: the defaults).
        ckpt: keep the attacker there and reuse it while its options and training views stay the same (None:
            train it afresh).

    Raises:
        ConfigError: no training map, or views the U-Net cannot take.
    """
    options = options or InversionOptions()
    if not attack_maps:
        raise ConfigError("map inversion needs at least one map of another scene to train the attacker on")
    return _train([s for m in attack_maps for s in options.samples(m)], options, ckpt)


def _train(train_s: Sequence[AttackSample], options: InversionOptions, ckpt: str | Path | None) -> MapAttacker:
    if not train_s:
        raise ConfigError("the attacker's training maps have no registered view")
    size = _one_size(train_s, options.depth)
    scale = SparseFeatureDataset.scale_for(train_s)
    digests = frozenset(_digest(s) for s in train_s)
    conf = AttackConfig(steps=options.steps, batch_size=options.batch_size, lr=options.lr, seed=options.seed,
                        base_channels=options.base_channels, depth=options.depth,
                        reuse_attack=ckpt is not None)  # fmt: skip
    key = json.dumps({"options": dataclasses.asdict(options), "scale": scale, "views": sorted(digests)})
    data = SparseFeatureDataset(train_s, scale)
    with tempfile.TemporaryDirectory() as tmp:
        model = train_attack(data, conf, Path(ckpt) if ckpt else Path(tmp) / "attack.ckpt", key, None)
    channels = int(data[0]["features"].shape[0])
    return MapAttacker(model, scale, channels, size, options, len(train_s), digests)


def _audit(attacker: MapAttacker, samples: Sequence[AttackSample]) -> tuple[list[dict[str, Any]], list[np.ndarray]]:
    """Per audited view: its fidelity inside / outside the class mask and the share of its points on the class; and
    the reconstructions, ``(H,W,3)`` uint8 RGB."""
    data = SparseFeatureDataset(samples, attacker.scale)
    rows, recons = [], []
    with torch.no_grad():
        for i, s in enumerate(data.samples):
            item = data[i]
            recon = attacker.model(item["features"][None])[0]
            row = {"image": s.name, "points": len(s.features)}
            row |= masked_fidelity(recon, item["image"], item["mask"])
            row["points_in_mask"] = feature_leakage(s.features.keypoints, s.features.descriptors, s.mask)[
                "keypoints_in_mask"
            ]
            rows.append(row)
            recons.append((recon.clamp(0, 1).permute(1, 2, 0).numpy() * 255).round().astype(np.uint8))
    return rows, recons


def _probe(detector: PersonDetector, samples: Sequence[AttackSample], recons: Sequence[np.ndarray]) -> dict[str, float]:
    """The person detector's precision and recall on the reconstructions and on the same views' originals."""
    masks = [s.mask for s in samples]
    found = person_detection_probe(recons, masks, detector)
    original = person_detection_probe([s.image for s in samples], masks, detector)
    return {"yolo_precision": found["precision"], "yolo_recall": found["recall"],
            "yolo_precision_original": original["precision"], "yolo_recall_original": original["recall"]}  # fmt: skip


def _means(rows: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    out = {}
    for key in (*PER_VIEW, "points", "points_in_mask"):
        vals = np.array([r[key] for r in rows], float)
        out[key] = float(np.nanmean(vals)) if np.isfinite(vals).any() else float("nan")
    return out


def audit_maps(
    attacker: MapAttacker,
    audited: Mapping[str, MapViews | Sequence[MapViews]],
    detector: PersonDetector | None = None,
) -> dict[str, dict[str, Any]]:
    """Reconstruct every view of each audited group of maps with ``attacker``, from the maps alone.

    Args:
        attacker: from :func:`train_map_attacker`.
        audited: label -> the map under audit (with its views' class masks) or several maps; the means of a label
            are over all its views.
        detector: the privacy audit's person probe (:class:`~semavoid.privacy.probes.YoloPersons`, or any
            ``(H,W,3) uint8 RGB -> (K,4)`` boxes): adds ``yolo_precision`` and ``yolo_recall`` of its person boxes
            on the reconstructions against the masks' connected components (IoU >= 0.5), and the same on the
            originals (``yolo_precision_original``, ``yolo_recall_original``), at the attacker's view size.

    Returns:
        label -> means over its views of ``mae_in``, ``mae_out``, ``psnr_in``, ``psnr_out``, ``ssim_in``,
        ``ssim_out`` (inside / outside the class masks) and ``error_ratio`` (per view ``mae_in / mae_out``; views
        without class pixels left out), ``points`` and ``points_in_mask`` (projected points per view and their
        share on the class), ``views``, ``attack_views``, ``descriptor_scale`` and ``per_view`` (one row per view,
        ``map``: the index of its map in the label's sequence).

    Raises:
        DataError: an audited view is among the attacker's training views.
        ConfigError: audited views of another size or descriptor dimension than the attacker's.
    """
    per_label = {k: [attacker.options.samples(m) for m in _maps(g)] for k, g in audited.items()}
    for label, per_map in per_label.items():
        _check_audited(attacker, label, [s for views in per_map for s in views])
    return {label: _audit_group(attacker, per_map, detector) for label, per_map in per_label.items()}


def _maps(group: MapViews | Sequence[MapViews]) -> list[MapViews]:
    return [group] if isinstance(group, MapViews) else list(group)


def _check_disjoint(train_digests: set[str] | frozenset[str], audited: Sequence[AttackSample]) -> None:
    if any(_digest(s) in train_digests for s in audited):
        raise DataError("an audited view is also among the attacker's training views: train on maps of other scenes")


def _check_audited(attacker: MapAttacker, label: str, samples: Sequence[AttackSample]) -> None:
    """The audited views are none of the attacker's and have its size and input channels."""
    _check_disjoint(attacker.digests, samples)
    if samples and _one_size(samples, attacker.options.depth) != attacker.size:
        raise ConfigError(f"{label}: views of {samples[0].image.shape[:2]}, the attacker's are {attacker.size}: "
                          "give size=(H, W)")  # fmt: skip
    dims = {s.features.descriptors.shape[0] + 1 for s in samples}
    if dims - {attacker.channels}:
        extra = 1 + 3 * attacker.options.colour  # the occupancy channel and the colour are not the descriptor's
        raise ConfigError(f"{label}: {sorted(d - extra for d in dims)}-dim descriptors, the attacker reads "
                          f"{attacker.channels - extra}-dim ones")  # fmt: skip


def _audit_group(
    attacker: MapAttacker, per_map: Sequence[Sequence[AttackSample]], detector: PersonDetector | None = None
) -> dict[str, Any]:
    samples = [s for views in per_map for s in views]
    rows, recons = _audit(attacker, samples)
    for row, index in zip(rows, [i for i, views in enumerate(per_map) for _ in views]):
        row["map"] = index
    probe = _probe(detector, samples, recons) if detector is not None else {}
    return _means(rows) | probe | {"views": len(rows), "attack_views": attacker.views,
                                   "descriptor_scale": attacker.scale, "per_view": rows}  # fmt: skip


def invert_maps(
    audited: Mapping[str, MapViews | Sequence[MapViews]], attack_maps: Sequence[MapViews], **options: Any
) -> dict[str, dict[str, Any]]:
    """Train one attacker on ``attack_maps`` (maps of other scenes), then audit every group of ``audited`` with it
    (:func:`train_map_attacker`, :func:`audit_maps`; ``options``: :class:`InversionOptions`).

    The paper's protocol is one attacker trained on the original detector's features and applied to every method:
    ``attack_maps`` made with the teacher, ``audited`` ``{"teacher": ..., "student": ...}``. An attacker trained on
    each method's own maps (one call per method) is the adaptive protocol.
    """
    opts = _options(options)
    if not attack_maps:
        raise ConfigError("map inversion needs at least one map of another scene to train the attacker on")
    train_s = [s for m in attack_maps for s in opts.samples(m)]
    per_label = {k: [opts.samples(m) for m in _maps(g)] for k, g in audited.items()}
    audited_s = [s for per_map in per_label.values() for views in per_map for s in views]
    _check_disjoint({_digest(s) for s in train_s}, audited_s)  # before any training
    _one_size([*train_s, *audited_s], opts.depth)
    attacker = _train(train_s, opts, None)
    for label, per_map in per_label.items():
        _check_audited(attacker, label, [s for views in per_map for s in views])
    return {label: _audit_group(attacker, per_map) for label, per_map in per_label.items()}


def _options(options: Mapping[str, Any]) -> InversionOptions:
    """``options`` as :class:`InversionOptions` (a size may be a tuple); an unknown name is a clear error."""
    valid = [f.name for f in dataclasses.fields(InversionOptions)]
    unknown = sorted(set(options) - set(valid))
    if unknown:
        raise ConfigError(f"unknown inversion option(s) {unknown}; valid: {valid}")
    size = options.get("size")
    return InversionOptions(**{**options, "size": None if size is None else list(size)})


def invert_map(
    audited: MapViews | Sequence[MapViews], attack_maps: Sequence[MapViews], **options: Any
) -> dict[str, Any]:
    """:func:`invert_maps` of one audited map (or several, means over all their views): its figures."""
    return invert_maps({"audited": audited}, attack_maps, **options)["audited"]
