"""What every semavoid command shares: one-line error reports, the typed options of a command (and, re-exported,
the config helpers)."""

from __future__ import annotations

import sys
from typing import Any, TypeVar

from omegaconf import DictConfig, OmegaConf

from ..config import instantiate_config
from ..errors import ConfigError, SemavoidError
from ..utils import ensure_writable

__all__ = ["ensure_writable", "instantiate_config", "one_line", "options", "report_and_exit"]

T = TypeVar("T")


def one_line(exc: BaseException) -> str:
    """The error's own message; for one re-raised from a DataLoader worker, the last line of the worker's traceback."""
    text = str(exc).strip()
    if "Original Traceback" in text:
        last = text.splitlines()[-1]
        text = last.split(": ", 1)[1] if ": " in last else last
    return text


def report_and_exit(prog: str, exc: SemavoidError) -> None:
    """Print ``<prog>: error: <message>`` (no traceback wall: our errors say what is wrong) and exit with 2."""
    print(f"{prog}: error: {one_line(exc)}", file=sys.stderr)
    sys.exit(2)


def options(cfg: DictConfig, schema: type[T], example: str) -> T:
    """A command's composed config as its dataclass ``schema`` (Hydra already checked the keys and types against
    the schema it was composed on); a value left ``???`` is a :class:`ConfigError` naming it, with ``example``."""
    missing = [str(k) for k in cfg if OmegaConf.is_missing(cfg, str(k))]
    if missing:
        raise ConfigError(f"set {', '.join(f'{k}=...' for k in missing)} (e.g. {example})")
    obj: Any = OmegaConf.to_object(cfg)
    if not isinstance(obj, schema):
        raise TypeError(f"the config was not composed on {schema.__name__}")
    return obj
