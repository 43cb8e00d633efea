"""The start-up check of a training config, over the section schemas of :mod:`semavoid.schemas`.

Every section is validated where it enters: unknown keys (typos) and wrong types fail with the valid keys listed.
Instantiated sections (``data``, detectors) are checked against their constructor's signature.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import fields
from typing import Any

from hydra.utils import get_method, instantiate
from omegaconf import DictConfig, OmegaConf, open_dict
from omegaconf.errors import OmegaConfBaseException

from .errors import ConfigError, SemavoidError
from .schemas import TRAINABLE, LossConfig, MetricsConfig, OptimConfig, PathsConfig, StudentConfig, SummaryConfig
from .utils import check_kwargs

__all__ = [
    "section",
    "check_target_kwargs",
    "instantiate_config",
    "validate_train_config",
    "ablation_configs",
]


def section(cfg: Any, schema: type, name: str) -> Any:
    """Validate one config mapping against a dataclass schema and return a schema instance."""
    if isinstance(cfg, DictConfig):
        cfg = OmegaConf.to_container(cfg, resolve=True)  # interpolations point outside the section
    try:
        merged = OmegaConf.merge(OmegaConf.structured(schema), cfg if cfg is not None else {})
    except OmegaConfBaseException as exc:
        valid = [f.name for f in fields(schema)]
        raise ConfigError(
            f"invalid '{name}' config: {exc.msg if hasattr(exc, 'msg') else exc}; valid keys: {valid}"
        ) from None
    return OmegaConf.to_object(merged)


def check_target_kwargs(name: str, spec: Mapping[str, Any]) -> None:
    """Fail on keys of an ``_target_`` section that the target does not accept."""
    target = spec.get("_target_")
    if target is None:
        raise ConfigError(f"'{name}' needs a _target_")
    try:
        fn = get_method(target)
    except Exception as exc:
        raise ConfigError(f"'{name}._target_' {target!r} cannot be imported: {exc}") from None
    check_kwargs(fn, spec, f"'{name}' ({target})")


def instantiate_config(node: Any) -> Any:
    """Hydra's ``instantiate``, re-raising semavoid's own errors unwrapped so the CLIs report them in one line."""
    try:
        return instantiate(node)
    except Exception as exc:
        cause: BaseException | None = exc
        while cause is not None and not isinstance(cause, SemavoidError):
            cause = cause.__cause__ or cause.__context__
        if cause is not None:
            raise cause from None
        raise


TOP_LEVEL = {
    "data",
    "teacher",
    "student",
    "loss",
    "optim",
    "metrics",
    "trainer",
    "callbacks",
    "logger",
    "seed",
    "paths",
    "ckpt_path",
    "task_name",
    "summary",
    "export_student",
    "augment",
    "save_teacher",
    "ablations",
}


def loss_problems(loss: LossConfig) -> list[str]:
    """What is out of range in a loss config (empty when valid)."""
    problems = []
    if loss.mass_weight < 0 or loss.train_dilate < 0 or loss.mass_floor <= 0:
        problems.append("loss.mass_weight and loss.train_dilate must be >= 0, loss.mass_floor > 0")
    if loss.mass_form not in ("linear", "log"):
        problems.append(f"loss.mass_form must be linear or log, got {loss.mass_form!r}")
    if loss.nonfinite_teacher not in ("skip_step", "skip_image"):
        problems.append(f"loss.nonfinite_teacher must be skip_step or skip_image, got {loss.nonfinite_teacher!r}")
    if loss.preserve_weight < 0:
        problems.append(f"loss.preserve_weight must be >= 0, got {loss.preserve_weight}")
    keep = loss.preserve_keypoints
    if keep is not None and (isinstance(keep, bool) or not isinstance(keep, int) or keep < 0):
        problems.append(f"loss.preserve_keypoints must be null or an integer >= 0, got {keep!r}")
    peaks = loss.peak_keypoints
    if loss.peak_weight < 0 or loss.peak_margin < 0:
        problems.append(
            f"loss.peak_weight and loss.peak_margin must be >= 0, got {loss.peak_weight} and {loss.peak_margin}"
        )
    if isinstance(peaks, bool) or not isinstance(peaks, int) or peaks < 1:
        problems.append(f"loss.peak_keypoints must be an integer >= 1, got {peaks!r}")
    if loss.descriptor_weight < 0:
        problems.append(f"loss.descriptor_weight must be >= 0, got {loss.descriptor_weight}")
    if loss.descriptor not in ("cosine", "l2"):
        problems.append(f"loss.descriptor must be cosine or l2, got {loss.descriptor!r}")
    samples = loss.descriptor_samples
    if samples is not None and (isinstance(samples, bool) or not isinstance(samples, int) or samples < 0):
        problems.append(f"loss.descriptor_samples must be null or an integer >= 0, got {samples!r}")
    if loss.max_skips_in_a_row < 1:
        problems.append(f"loss.max_skips_in_a_row must be >= 1, got {loss.max_skips_in_a_row}")
    return problems


def _check_ranges(loss: LossConfig, optim: OptimConfig, metrics: MetricsConfig) -> None:
    problems = loss_problems(loss)
    if not 0 < optim.plateau_factor < 1:
        problems.append(f"optim.plateau_factor must be in (0, 1), got {optim.plateau_factor}")
    if optim.plateau_patience < 1 or optim.warmup_steps < 0 or optim.lr <= 0:
        problems.append("optim.plateau_patience must be >= 1, optim.warmup_steps >= 0 and optim.lr > 0")
    if optim.decay_steps and optim.decay_steps <= optim.warmup_steps:
        problems.append(
            f"optim.decay_steps ({optim.decay_steps}) must be 0 (no decay) or more than optim.warmup_steps "
            f"({optim.warmup_steps})"
        )
    if metrics.nms > 1 and metrics.nms % 2 == 0:
        problems.append(f"metrics.nms must be odd (or 0 for none), got {metrics.nms}")
    if not metrics.ks or min(metrics.ks) < 1 or metrics.k < 1:
        problems.append(f"metrics.ks and metrics.k must be positive budgets, got {metrics.ks} and {metrics.k}")
    if problems:
        raise ConfigError("; ".join(problems))


def validate_train_config(cfg: DictConfig) -> None:
    """Check every section of the training config; raises :class:`ConfigError` naming the bad key."""
    unknown = sorted(set(cfg.keys()) - TOP_LEVEL)
    if unknown:
        raise ConfigError(f"unknown top-level config key(s) {unknown}; valid: {sorted(TOP_LEVEL)}")
    sections = {
        name: section(cfg.get(name), schema, name)
        for name, schema in (
            ("loss", LossConfig),
            ("optim", OptimConfig),
            ("metrics", MetricsConfig),
            ("summary", SummaryConfig),
            ("paths", PathsConfig),
        )
    }
    _check_ranges(sections["loss"], sections["optim"], sections["metrics"])
    for name, ablation in ablation_configs(cfg).items():  # a bad ablation fails now, not after the main training
        try:
            validate_train_config(ablation)
        except ConfigError as exc:
            raise ConfigError(f"ablations.{name}: {exc}") from None
    student = section(cfg.student, StudentConfig, "student")
    if student.init not in ("teacher", "scratch"):
        raise ConfigError(f"student.init must be 'teacher' or 'scratch', got {student.init!r}")
    if student.trainable not in TRAINABLE:
        raise ConfigError(f"student.trainable must be 'all' or 'detection_head', got {student.trainable!r}")
    check_target_kwargs("data", cfg.data)
    for name, node in (cfg.get("callbacks") or {}).items():
        if node is not None:
            check_target_kwargs(f"callbacks.{name}", node)
    if cfg.get("logger"):
        check_target_kwargs("logger", cfg.logger)
    check_target_kwargs("augment", {"_target_": "semavoid.data.augment.BatchAugment", **cfg.augment})
    from lightning import Trainer

    check_kwargs(Trainer, cfg.trainer, "trainer (lightning.Trainer)", exclude=("callbacks", "logger", "plugins"))


_UNSET = object()


def ablation_configs(cfg: DictConfig) -> dict[str, DictConfig]:
    """The run of each entry of ``ablations`` (``{name: [key=value, ...]}``, values parsed as YAML): ``cfg`` with
    those overrides of existing keys, writing into ``<paths.output_dir>/<name>``, without ablations of its own.

    Raises:
        ConfigError: ``ablations`` is not such a mapping, or an override names a key the config does not have.
    """
    spec = cfg.get("ablations") or {}
    if not isinstance(spec, Mapping) or not all(OmegaConf.is_list(v) for v in spec.values()):
        raise ConfigError(f"ablations must map a name to a list of key=value overrides, got {spec!r}")
    out = {}
    for name, overrides in spec.items():
        run = copy.deepcopy(cfg)
        with open_dict(run):
            run.ablations, run.paths.output_dir = {}, f"{cfg.paths.output_dir}/{name}"
        for override in overrides:
            key, eq, _ = str(override).partition("=")
            if not eq or OmegaConf.select(run, key, default=_UNSET) is _UNSET:
                raise ConfigError(f"ablations.{name}: {override!r} is not a key=value override of an existing key")
            OmegaConf.update(run, key, OmegaConf.select(OmegaConf.from_dotlist([str(override)]), key), merge=False)
        out[str(name)] = run
    return out
