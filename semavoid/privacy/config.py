"""The privacy benchmark's settings (``benchmark=privacy``), one dataclass per part: the attack's network and
training (:class:`AttackConfig`, all that :func:`~semavoid.privacy.attack.train_attack` reads), the attack protocol
(:class:`AttackerConfig`), the probes (:class:`ProbeConfig`, :class:`ReidConfig`) and the audit as a whole
(:class:`PrivacyConfig`, which is all of them). The keys stay flat, as ``conf/benchmark/privacy.yaml`` writes them,
and each part's ranges are checked when it is made, so a bad value fails before any image is read.

This module imports no other module of :mod:`semavoid.privacy`: every part may import it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import PurePath
from typing import Any

from ..errors import ConfigError

__all__ = [
    "ATTACKER_BUDGETS",
    "ATTACKS",
    "VGG16_URL",
    "AttackConfig",
    "AttackerConfig",
    "PrivacyConfig",
    "ProbeConfig",
    "ReidConfig",
]

ATTACKS = ("adaptive", "fixed")
# each: one fixed attacker per budget; all: one for every budget (InvSfM trains one network over point densities)
ATTACKER_BUDGETS = ("each", "all")
VGG16_URL = "https://download.pytorch.org/models/vgg16-397923af.pth"  # torchvision's ImageNet VGG16


class _Checked:
    """A settings dataclass whose :meth:`_problems` fail as one :class:`~semavoid.errors.ConfigError` when it is
    made (directly, or by OmegaConf from the merged YAML)."""

    _what = "benchmark"  # the prefix of its error: where the keys live

    def _problems(self) -> list[str]:
        """Every out-of-range value, one phrase each (a subclass adds its own to ``super()._problems()``)."""
        return []

    def __post_init__(self) -> None:
        if problems := self._problems():
            raise ConfigError(f"{self._what}: " + "; ".join(problems))


@dataclass
class ReidConfig(_Checked):
    """``benchmark.reid``: the re-identification model and protocol (see
    :class:`~semavoid.privacy.reid_ranking.ReidEmbedder`)."""

    _what = "benchmark.reid"

    backend: str = "torchreid"
    model: Any = "osnet_x1_0"
    weights: str = ""
    boxes: list[str] = field(default_factory=lambda: ["gt"])  # gt and/or yolo (needs benchmark.yolo_weights)
    cross_camera: bool = True
    crop_size: list[int] = field(default_factory=lambda: [256, 128])
    batch_size: int = 64
    min_visible: float = 0.5  # queries cut by the square crop below this fraction are dropped (not full frames)
    max_gallery_frames: int = 0  # 0: every test frame
    device: str = "cpu"

    def _problems(self) -> list[str]:
        out = super()._problems()
        if self.batch_size < 1 or len(self.crop_size) != 2 or min(self.crop_size) < 8 or not 0 <= self.min_visible <= 1:
            out.append("batch_size >= 1, crop_size [H, W] of at least 8 pixels, min_visible in [0, 1]")
        return out


@dataclass
class AttackConfig(_Checked):
    """The inversion attack: its U-Net (width ``base_channels`` of the finest level, ``depth`` downsamplings,
    ``refine``: a second U-Net), its input (``with_score``: the keypoint score as one more channel) and its training
    (``steps`` of Adam at ``lr`` on ``batch_size`` samples, seeded; L1 [+ ``perceptual_weight`` x VGG16 perceptual])."""

    _what = "inversion attack"

    seed: int = 0
    steps: int = 400
    batch_size: int = 8
    lr: float = 2e-3
    base_channels: int = 16
    depth: int = 3
    refine: bool = False
    with_score: bool = False
    reuse_attack: bool = True  # reuse the checkpoint trained with the same settings, features and images
    accelerator: str = "cpu"  # where the attack trains (cpu, gpu, auto)
    perceptual_weight: float = 0.0
    perceptual_weights: str = VGG16_URL
    perceptual_layers: list[str] = field(default_factory=lambda: ["relu1_2", "relu2_2", "relu3_3"])

    def _problems(self) -> list[str]:
        out = super()._problems()
        if self.batch_size < 1 or self.steps < 1:
            out.append("batch_size and steps must be >= 1")
        if self.depth < 1:
            out.append(f"depth must be >= 1, got {self.depth}")
        if self.perceptual_weight < 0:
            out.append(f"perceptual_weight must be >= 0, got {self.perceptual_weight}")
        return out


@dataclass
class AttackerConfig(AttackConfig):
    """The attack protocol over the attack itself: ``attack: adaptive`` (one attacker per method, on its own
    features) or ``fixed`` (one attacker trained on ``attacker_features``, a ``conf/features`` name or ``.yaml``
    merged with ``attacker_overrides``, applied to every method; per budget or, ``attacker_budgets: all``, one for
    every budget)."""

    _what = "benchmark"

    attack: str = "adaptive"
    attacker_features: str = "dedode"
    attacker_overrides: dict[str, Any] | None = None
    attacker_budgets: str = "each"

    def _problems(self) -> list[str]:
        out = super()._problems()
        if self.attack not in ATTACKS:
            out.append(f"attack must be one of {list(ATTACKS)}, got {self.attack!r}")
        if self.attacker_budgets not in ATTACKER_BUDGETS:
            out.append(f"attacker_budgets must be one of {list(ATTACKER_BUDGETS)}, got {self.attacker_budgets!r}")
        return out

    @property
    def attacker_label(self) -> str:
        """The fixed attacker's feature method as the logs, the results and the report name it."""
        return PurePath(self.attacker_features).stem


@dataclass
class ProbeConfig(_Checked):
    """The optional probes on the audited and reconstructed images: ``probes`` (``yolo``: person precision/recall
    with the ultralytics detector ``yolo_weights``; ``reid``: re-identification, :class:`ReidConfig`)."""

    probes: list[str] = field(default_factory=list)
    yolo_weights: str = ""
    yolo_confidence: float = 0.25
    yolo_device: str = "cpu"
    cpu_nms_fallback: bool = False  # ultralytics' pure-torch NMS where torchvision's compiled ops do not load
    reid: ReidConfig = field(default_factory=ReidConfig)

    def _problems(self) -> list[str]:
        out = super()._problems()
        if not 0 < self.yolo_confidence < 1:
            out.append(f"yolo_confidence must be in (0, 1), got {self.yolo_confidence}")
        return out


@dataclass
class PrivacyConfig(AttackerConfig, ProbeConfig):
    """``benchmark=privacy``: the images (``source``: synthetic | folder | prw, their counts, ``size``, masks),
    the keypoint ``budgets`` (fractions of each image's pixels), the attack and its protocol
    (:class:`AttackerConfig`) and the probes (:class:`ProbeConfig`). ``conf/benchmark/privacy.yaml`` documents
    every key."""

    source: str = "synthetic"
    num_attack: int = 256
    num_audit: int = 32
    size: int = 96
    classes: list[str] = field(default_factory=lambda: ["person"])
    attack_images: str = ""
    audit_images: str = ""
    audit_masks: str = ""
    mask_values: dict[str, int] = field(default_factory=lambda: {"person": 255})
    budgets: dict[str, float] = field(default_factory=lambda: {"lkt": 0.0027, "hkt": 0.0107})
    prw_full_frames: bool = False
    grid_images: int = 4
    prw_root: str = ""
    max_keypoints: int = 200000

    def _problems(self) -> list[str]:
        out = super()._problems()
        if self.num_audit < (0 if self.source == "prw" else 1):  # PRW: 0 audits every query frame
            out.append("num_audit must be >= 1 (source=prw: 0 for every query frame)")
        if self.num_attack < 1:
            out.append("num_attack must be >= 1")
        if not self.budgets or any(not 0 < f <= 1 for f in self.budgets.values()):
            out.append(f"budgets must map names to fractions of the pixels in (0, 1], got {dict(self.budgets)}")
        if self.depth >= 1 and self.size % 2**self.depth:
            out.append(f"size must be a multiple of 2**depth = {2**self.depth}, got {self.size}")
        return out
