"""From a composed config to typed, checked objects, once, where a command starts.

:func:`parse_train_config` turns the ``semavoid`` config into a :class:`~semavoid.config.sections.TrainConfig`;
:func:`parse_section` is the one merge of a mapping into a dataclass schema, also used by the evaluation registries
and ``semavoid export``. Sections built by ``_target_`` (``data``, callbacks, the logger, the trainer)
are checked against their constructor's signature.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields, is_dataclass
from typing import Any, TypeVar

from hydra.utils import get_method, instantiate
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from ..errors import ConfigError, SemavoidError
from ..utils import check_kwargs
from .sections import TrainConfig

__all__ = [
    "parse_section",
    "parse_train_config",
    "check_target_kwargs",
    "instantiate_config",
]

T = TypeVar("T")


def _omegaconf_problem(exc: OmegaConfBaseException) -> str:
    """``<full key>: <what is wrong>`` from OmegaConf's several-line message, plus the valid keys where a key was
    unknown."""
    msg = str(getattr(exc, "msg", None) or exc).splitlines()[0]
    key = getattr(exc, "full_key", None)
    owner = getattr(exc, "object_type", None)
    if "not in" in msg and is_dataclass(owner):
        msg = f"unknown option; valid keys: {[f.name for f in fields(owner)]}"
    return f"{key}: {msg}" if key else msg


def parse_section(schema: type[T], conf: Any, what: str) -> T:
    """``conf`` (a mapping or DictConfig; None = all defaults) merged into the dataclass ``schema`` and built, so
    its ``__post_init__`` checks run.

    Raises:
        ConfigError: an unknown key (naming it and the valid keys), a wrong type or a value outside its choices.
    """
    if isinstance(conf, DictConfig):
        conf = OmegaConf.to_container(conf, resolve=True)  # interpolations may point outside the section
    conf = {} if conf is None else conf
    valid = [f.name for f in fields(schema)]
    unknown = sorted(str(k) for k in conf if k not in valid)
    if unknown:
        raise ConfigError(f"{what} got unknown option(s) {unknown}; valid keys: {valid}")
    try:
        return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(schema), conf))  # type: ignore[return-value]
    except OmegaConfBaseException as exc:
        raise ConfigError(f"invalid {what} config: {_omegaconf_problem(exc)}") from None


def parse_train_config(cfg: DictConfig) -> TrainConfig:
    """The composed ``semavoid`` config as a typed object, every section checked.

    Raises:
        ConfigError: naming the bad key, before anything is built.
    """
    return _parse_run(cfg)


def _parse_run(cfg: DictConfig) -> TrainConfig:
    run = parse_section(TrainConfig, cfg, "training")
    check_target_kwargs("data", run.data)
    for name, node in run.callbacks.items():
        if node is not None:
            check_target_kwargs(f"callbacks.{name}", node)
    if run.logger:
        check_target_kwargs("logger", run.logger)
    from lightning import Trainer

    check_kwargs(Trainer, run.trainer, "trainer (lightning.Trainer)", exclude=("callbacks", "logger", "plugins"))
    return run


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
