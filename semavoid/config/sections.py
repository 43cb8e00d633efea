"""The typed sections of the training config: one dataclass per section, the one source of their defaults.

Hydra composes the YAML files of ``semavoid/conf`` on top of :class:`TrainConfig` (registered in the ConfigStore by
:mod:`semavoid.config.store`), so an unknown key, a wrong type or a choice outside its Enum fails at compose time;
the range checks run in each section's ``__post_init__``, whether it is built by :func:`~semavoid.config.parse_section`
or in Python. Every error names the key and what it may be.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from enum import Enum
from typing import Any

from ..errors import ConfigError
from .choices import DescriptorDistance, MassForm, NonfiniteTeacher, StudentInit, Trainable

__all__ = [
    "LossConfig",
    "OptimConfig",
    "MetricsConfig",
    "StudentConfig",
    "SummaryConfig",
    "MatchingCheckConfig",
    "PathsConfig",
    "TrainConfig",
    "plain",
]


def _count(value: Any, least: int) -> bool:
    """An integer (not a bool) of at least ``least``."""
    return isinstance(value, int) and not isinstance(value, bool) and value >= least


def _raise(problems: list[str]) -> None:
    if problems:
        raise ConfigError("; ".join(problems))


@dataclass
class LossConfig:
    """``loss`` section: the paper's masked KL and the optional terms added to it (each off at weight 0).

    Attributes:
        mass_weight: weight of the optional extra term on the student's probability mass m on the mask; 0 in the
            paper's recipes.
        mass_form: ``linear`` adds ``w * m``; ``log`` adds ``w * log(1 + m / mass_floor)``, whose push on the mask
            does not fade as m shrinks (it fades only once m is below ``mass_floor``).
        mass_floor: see ``mass_form`` (> 0).
        train_dilate: pixels by which training masks are grown for the loss only (metrics use exact masks).
        preserve_weight: weight of the optional term that keeps the student's logits off the (training) mask equal
            to the teacher's up to a constant (:func:`~semavoid.losses.logit_preservation`); 0 in the paper. The KL
            weighs pixels by the teacher's probability, so it barely holds the weaker peaks that make up most of a
            top-64; this term holds them while the mass term pushes the student off the mask.
        preserve_keypoints: ``N``: the preservation term covers only the 5x5 neighbourhoods of the teacher's
            top-``N`` keypoints off the mask (the pixels that decide which keypoints come out), so it can hold them
            tightly without holding the rest of the map; ``null`` or 0: every unmasked pixel.
        peak_weight: weight of the optional hinge that keeps each of the teacher's top-``peak_keypoints``
            keypoints off the mask the strict maximum of its 5x5 window in the student's map, by ``peak_margin``
            logits (:func:`~semavoid.distill.peaks.peak_prominence_hinge`); 0 in the paper. A weak keypoint beside a
            stronger one is lost when the student's map tilts by a fraction of a logit; this term holds where the
            peaks are, not the values of the map.
        peak_keypoints: how many of the teacher's keypoints the peak term holds (>= 1).
        peak_margin: logits by which each held keypoint should top its window (>= 0).
        nonfinite_teacher: ``skip_step``: NaN/inf teacher logits in any image on any process skip the optimizer step
            on every process (as AMP's GradScaler does for non-finite gradients); ``skip_image``: only those images
            leave the loss. Either way they are counted. A step with no usable image anywhere is always skipped.
        max_skips_in_a_row: this many skipped steps in a row stop the training with an error (the masks or the
            teacher are broken; the last checkpoint is kept).
        descriptor_weight: weight λ of the term that pulls the student's dense descriptors towards the frozen
            teacher's on unmasked pixels (:func:`~semavoid.losses.descriptor_distillation`); 0 in the paper. Needs a
            detector with descriptors of its own (DISK, ALIKED, XFeat).
        descriptor: ``cosine`` (``1 - cos``) or ``l2`` (squared distance of the normalised descriptors).
        descriptor_samples: cells per image on which the descriptor term is evaluated, drawn uniformly at random
            among the unmasked ones at every step (an unbiased estimate of the mean over all of them; only the drawn
            cells are normalised and get a gradient); ``null`` or 0: every unmasked cell.
    """

    mass_weight: float = 0.0
    mass_form: MassForm = MassForm.linear
    mass_floor: float = 1e-3
    train_dilate: int = 0
    preserve_weight: float = 0.0
    preserve_keypoints: int | None = None
    peak_weight: float = 0.0
    peak_keypoints: int = 128
    peak_margin: float = 0.25
    nonfinite_teacher: NonfiniteTeacher = NonfiniteTeacher.skip_step
    max_skips_in_a_row: int = 100
    descriptor_weight: float = 0.0
    descriptor: DescriptorDistance = DescriptorDistance.cosine
    descriptor_samples: int | None = 1024

    def __post_init__(self) -> None:
        self.mass_form = MassForm.parse(self.mass_form, "loss.mass_form")
        self.nonfinite_teacher = NonfiniteTeacher.parse(self.nonfinite_teacher, "loss.nonfinite_teacher")
        self.descriptor = DescriptorDistance.parse(self.descriptor, "loss.descriptor")
        problems = []
        if self.mass_weight < 0 or self.train_dilate < 0 or self.mass_floor <= 0:
            problems.append("loss.mass_weight and loss.train_dilate must be >= 0, loss.mass_floor > 0")
        if self.preserve_weight < 0:
            problems.append(f"loss.preserve_weight must be >= 0, got {self.preserve_weight}")
        if self.preserve_keypoints is not None and not _count(self.preserve_keypoints, 0):
            problems.append(f"loss.preserve_keypoints must be null or an integer >= 0, got {self.preserve_keypoints!r}")
        if self.peak_weight < 0 or self.peak_margin < 0:
            problems.append(
                f"loss.peak_weight and loss.peak_margin must be >= 0, got {self.peak_weight} and {self.peak_margin}"
            )
        if not _count(self.peak_keypoints, 1):
            problems.append(f"loss.peak_keypoints must be an integer >= 1, got {self.peak_keypoints!r}")
        if self.descriptor_weight < 0:
            problems.append(f"loss.descriptor_weight must be >= 0, got {self.descriptor_weight}")
        if self.descriptor_samples is not None and not _count(self.descriptor_samples, 0):
            problems.append(f"loss.descriptor_samples must be null or an integer >= 0, got {self.descriptor_samples!r}")
        if self.max_skips_in_a_row < 1:
            problems.append(f"loss.max_skips_in_a_row must be >= 1, got {self.max_skips_in_a_row}")
        _raise(problems)


@dataclass
class OptimConfig:
    """``optim`` section: AdamW and the warm-up + plateau schedule (see :class:`~semavoid.distill.WarmupPlateau`);
    ``decay_steps`` > 0 adds a cosine decay that reaches ``min_lr`` at that step (0 in the paper)."""

    lr: float = 5e-4
    weight_decay: float = 1e-4
    betas: tuple[float, float] = (0.9, 0.999)
    warmup_steps: int = 500
    warmup_start_lr: float = 1e-9
    plateau_factor: float = 0.5
    plateau_patience: int = 30
    plateau_threshold: float = 1e-4
    min_lr: float = 0.0
    decay_steps: int = 0

    def __post_init__(self) -> None:
        problems = []
        if not 0 < self.plateau_factor < 1:
            problems.append(f"optim.plateau_factor must be in (0, 1), got {self.plateau_factor}")
        if self.plateau_patience < 1 or self.warmup_steps < 0 or self.lr <= 0:
            problems.append("optim.plateau_patience must be >= 1, optim.warmup_steps >= 0 and optim.lr > 0")
        if self.decay_steps and self.decay_steps <= self.warmup_steps:
            problems.append(
                f"optim.decay_steps ({self.decay_steps}) must be 0 (no decay) or more than optim.warmup_steps "
                f"({self.warmup_steps})"
            )
        _raise(problems)


@dataclass
class MetricsConfig:
    """``metrics`` section: how keypoints are chosen for avoidance metrics.

    Attributes:
        ks: keypoint budgets for on-mask rates and the avoidance curve.
        k: the budget reported in ``summary.json``.
        nms: odd NMS window (0 = none).
        border: border pixels without keypoints.
        kept_radius: pixels within which a student keypoint reproduces a teacher keypoint.
    """

    ks: list[int] = field(default_factory=lambda: [16, 32, 64, 128, 256])
    k: int = 64
    nms: int = 5
    border: int = 0
    kept_radius: float = 2.0

    def __post_init__(self) -> None:
        problems = []
        if self.nms > 1 and self.nms % 2 == 0:
            problems.append(f"metrics.nms must be odd (or 0 for none), got {self.nms}")
        if not self.ks or min(self.ks) < 1 or self.k < 1:
            problems.append(f"metrics.ks and metrics.k must be positive budgets, got {self.ks} and {self.k}")
        _raise(problems)


@dataclass
class MatchingCheckConfig:
    """``summary.matching``: teacher and student matched on an HPatches-layout set of scikit-image photos.

    Each of ``photos`` (``skimage.data`` names), resized to ``size`` (width, height), becomes a sequence ``v_<name>``
    of 5 random homographies (corners moved by up to ``strength`` of the size; ``seed``). Each detector gives its
    ``max_keypoints`` top logits (``nms`` window) with its own descriptors, matched by mutual nearest neighbours;
    ``teacher_mma@t``, ``student_mma@t``, ``teacher_mha@t``, ``student_mha@t`` are reported at ``thresholds`` px.
    """

    photos: list[str] = field(default_factory=lambda: ["astronaut", "coffee", "chelsea", "rocket", "camera"])
    size: tuple[int, int] = (320, 240)
    strength: float = 0.08
    seed: int = 0
    max_keypoints: int = 1024
    nms: int = 3
    thresholds: list[float] = field(default_factory=lambda: [3.0])


@dataclass
class SummaryConfig:
    """``summary`` section: ``max_batches`` limits the held-out summary (null = the whole test split);
    ``matching`` (null = off) adds the matching figures of :class:`MatchingCheckConfig`."""

    max_batches: int | None = None
    matching: MatchingCheckConfig | None = None


@dataclass
class PathsConfig:
    """``paths`` section: ``output_dir`` is the run directory (the CLI sets it to Hydra's)."""

    output_dir: str = "."


@dataclass
class StudentConfig:
    """``student`` section.

    Attributes:
        init: ``teacher`` (copy the teacher's weights) or ``scratch``.
        trainable: ``all`` (every parameter) or ``detection_head`` (only those that make the keypoint map, see
            :func:`~semavoid.detectors.train_detection_only`; everything shared with the descriptors stays
            bit-identical).
        detector: the student's detector spec (``${teacher}`` in ``copy_of_teacher`` and ``scratch``).
    """

    init: StudentInit = StudentInit.teacher
    trainable: Trainable = Trainable.all
    detector: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.init = StudentInit.parse(self.init, "student.init")
        self.trainable = Trainable.parse(self.trainable, "student.trainable")


@dataclass
class AugmentConfig:
    """``augment``: the on-device training augmentation (:class:`~semavoid.data.augment.BatchAugment`, whose
    defaults these are); all off, as in the paper.

    Attributes:
        hflip, vflip, jitter: probability per image of a horizontal flip, a vertical flip, a colour jitter.
        brightness, contrast, saturation, hue: the colour jitter's ranges (kornia ``ColorJitter``).
    """

    hflip: float = 0.0
    vflip: float = 0.0
    jitter: float = 0.0
    brightness: float = 0.2
    contrast: float = 0.2
    saturation: float = 0.2
    hue: float = 0.05

    def __post_init__(self) -> None:
        for name in ("hflip", "vflip", "jitter"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"augment.{name} is a probability in [0, 1], got {getattr(self, name)}")


@dataclass
class TrainConfig:
    """The whole ``semavoid`` config. ``data``, ``teacher``, ``trainer``, ``callbacks`` and ``logger`` come from
    their groups and are checked against the signature of what they build; the rest is typed here.

    Attributes:
        seed: seeds Lightning, the data order and the synthetic scenes.
        task_name: names the run directory (``outputs/<task_name>/<time>``).
        ckpt_path: resume from this checkpoint, or ``last`` = ``<output_dir>/checkpoints/last.ckpt``.
        export_student: write ``student.pt`` (with ``student.json``) from the best checkpoint.
        save_teacher: keep the frozen teacher's weights in checkpoints too.
    """

    data: Any
    teacher: Any
    student: StudentConfig = field(default_factory=StudentConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    trainer: dict[str, Any] = field(default_factory=dict)
    callbacks: dict[str, Any] = field(default_factory=dict)
    logger: Any = None
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    summary: SummaryConfig = field(default_factory=SummaryConfig)
    paths: PathsConfig = field(default_factory=PathsConfig)
    seed: int = 0
    task_name: str = "train"
    ckpt_path: str | None = None
    export_student: bool = True
    save_teacher: bool = False


def plain(section: Any) -> dict[str, Any]:
    """A section's fields as plain Python values (choices as their strings), for checkpoints and JSON."""
    return {f.name: (v.value if isinstance(v := getattr(section, f.name), Enum) else v) for f in fields(section)}
