"""What every semavoid command shares: one-line error reports, the typed options of a command (and, re-exported,
the config helpers)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any, TypeVar

from hydra.errors import ConfigCompositionException, MissingConfigException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import ConfigAttributeError, ConfigKeyError

from ..config import instantiate_config
from ..errors import ConfigError, SemavoidError
from ..utils import ensure_writable

__all__ = [
    "composition_error",
    "ensure_writable",
    "instantiate_config",
    "one_line",
    "options",
    "report_and_exit",
    "run_app",
]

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


def composition_error(exc: BaseException | None) -> str | None:
    """One line for a config Hydra could not compose: the unknown key and the valid keys of its section, or the
    group option that does not exist and the group's options; None for any other error.

    >>> composition_error(MissingConfigException("...", "loss/papr", ["paper", "avoid_mass"]))
    'loss=papr: loss has no option papr; options: [avoid_mass, paper]'
    """
    if isinstance(exc, MissingConfigException) and exc.missing_cfg_file and exc.options is not None:
        group, _, name = exc.missing_cfg_file.rpartition("/")
        line = f"{group}={name}: {group} has no option {name}; options: [{', '.join(sorted(exc.options))}]"
        if group == "features" and name.endswith("+SN"):  # compare=[NAME+SN]'s spelling, not a features option
            line += f"; the +SN baseline of one method is features={name.removesuffix('+SN')} sn=true"
        return line
    cause = exc.__cause__ if isinstance(exc, ConfigCompositionException) else None
    section = getattr(cause, "parent_node", None)
    if not isinstance(cause, ConfigKeyError | ConfigAttributeError) or not isinstance(section, DictConfig):
        return None
    key = str(cause.full_key or cause.key)
    where = key.rpartition(".")[0]
    valid = ", ".join(sorted(str(k) for k in section if where or k != "hydra"))  # the hydra section is Hydra's
    return f"unknown key {key}; valid {f'keys of {where}' if where else 'top-level keys'}: [{valid}]"


def run_app(prog: str, app: Callable[[], Any]) -> None:
    """Run the ``@hydra.main`` function ``app``. When Hydra cannot compose the config (a typo in an override or a
    file), its report ends with ``<prog>: error:`` and :func:`composition_error`'s line (the exit status stays
    Hydra's 1).

    Hydra prints its own report and exits with 1 before the command's code runs; the error it reported is the
    context of that exit (with ``HYDRA_FULL_ERROR=1`` it is raised instead, after the line).
    """
    try:
        app()
    except ConfigCompositionException as exc:
        if line := composition_error(exc):
            print(f"{prog}: error: {line}", file=sys.stderr)
        raise
    except SystemExit as exc:
        if exc.code == 1 and (line := composition_error(exc.__context__)):
            print(f"{prog}: error: {line}", file=sys.stderr)
        raise
