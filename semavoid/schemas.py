"""Structured schemas of the config sections that are not instantiated by ``_target_``.

Each is a dataclass whose fields are the section's keys; :func:`semavoid.config.section` merges a section into its
schema, so an unknown key or a wrong type fails with the valid keys listed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "LossConfig",
    "OptimConfig",
    "MetricsConfig",
    "StudentConfig",
    "SummaryConfig",
    "MatchingCheckConfig",
    "PathsConfig",
    "TRAINABLE",
]

TRAINABLE = ("all", "detection_head")  # the values of StudentConfig.trainable


@dataclass
class LossConfig:
    """``loss`` section.

    Attributes:
        mass_weight: weight of the optional extra term on the student's probability mass m on the mask; 0 in the
            paper's recipes.
        mass_form: ``linear`` adds ``w * m``; ``log`` adds ``w * log(1 + m / mass_floor)``, whose push on the mask
            does not fade as m shrinks (it fades only once m is below ``mass_floor``).
        mass_floor: see ``mass_form``.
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
    mass_form: str = "linear"
    mass_floor: float = 1e-3
    train_dilate: int = 0
    preserve_weight: float = 0.0
    preserve_keypoints: int | None = None
    peak_weight: float = 0.0
    peak_keypoints: int = 128
    peak_margin: float = 0.25
    nonfinite_teacher: str = "skip_step"
    max_skips_in_a_row: int = 100
    descriptor_weight: float = 0.0
    descriptor: str = "cosine"
    descriptor_samples: int | None = 1024


@dataclass
class OptimConfig:
    """``optim`` section: AdamW and the warm-up + plateau schedule (see :class:`~semavoid.distill.WarmupPlateau`);
    ``decay_steps`` > 0 adds a cosine decay that reaches 0 at that step (0 in the paper)."""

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
    """``paths`` section."""

    output_dir: str = "."


@dataclass
class StudentConfig:
    """``student`` section.

    Attributes:
        init: ``teacher`` (copy the teacher's weights) or ``scratch``.
        trainable: ``all`` (every parameter) or ``detection_head`` (only those that make the keypoint map, see
            :func:`~semavoid.detectors.train_detection_only`; everything shared with the descriptors stays
            bit-identical).
        detector: the student's detector spec.
    """

    init: str = "teacher"
    trainable: str = "all"
    detector: dict[str, Any] = field(default_factory=dict)
