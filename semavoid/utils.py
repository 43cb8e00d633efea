"""Small helpers every layer shares: constructor-argument checks, JSON-safe numbers, writable output folders, the
optional dependencies and the extra that installs each."""

from __future__ import annotations

import importlib
import inspect
import math
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from .errors import ConfigError, MissingResourceError

__all__ = ["check_kwargs", "json_number", "ensure_writable", "OPTIONAL", "require"]

# import name -> (distribution, the extra of pyproject.toml that installs it)
OPTIONAL: dict[str, tuple[str, str]] = {
    "onnx": ("onnx", "export"),
    "onnxruntime": ("onnxruntime", "export"),
    "pycolmap": ("pycolmap", "maps"),
    "poselib": ("poselib", "geometry"),
    "ultralytics": ("ultralytics", "seg"),
    "skimage": ("scikit-image", "matching"),
    "scipy": ("scipy", "prw"),
    "tensorboard": ("tensorboard", "tensorboard"),
    "hydra_plugins.hydra_submitit_launcher": ("hydra-submitit-launcher", "slurm"),
}


def check_kwargs(
    fn: Callable[..., Any],
    kwargs: Mapping[str, Any] | Iterable[str],
    what: str,
    *,
    extra: Iterable[str] = (),
    exclude: Iterable[str] = (),
) -> None:
    """Refuse keyword arguments that ``fn`` (a function or a class) does not take, listing the valid ones.

    Args:
        fn: what will be called with ``kwargs``; one taking ``**kwargs`` accepts everything.
        kwargs: the keyword arguments (or their names); names starting with ``_`` (Hydra's) are not checked.
        what: how the error names the caller, e.g. ``"detector TinyCNN"``.
        extra: names that are valid although ``fn`` does not take them (handled by the caller, e.g. ``weights``).
        exclude: parameters of ``fn`` that are not options (set by the caller, e.g. a Trainer's ``callbacks``).

    Raises:
        ConfigError: ``"<what> got unknown option(s) [...]; valid options: [...]"``.
    """
    params = inspect.signature(fn).parameters
    if any(p.kind is p.VAR_KEYWORD for p in params.values()):
        return
    skip = set(exclude) | {"self"}
    valid = [p for p, v in params.items() if p not in skip and v.kind is not v.VAR_POSITIONAL] + list(extra)
    unknown = sorted(k for k in kwargs if k not in valid and not str(k).startswith("_"))
    if unknown:
        raise ConfigError(f"{what} got unknown option(s) {unknown}; valid options: {valid}")


def json_number(value: Any, digits: int | None = None) -> Any:
    """``value`` as JSON can hold it: NaN -> None, +-inf -> ``"inf"``/``"-inf"``, floats rounded to ``digits``."""
    if isinstance(value, float | np.floating):
        v = float(value)
        if math.isnan(v):
            return None
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return round(v, digits) if digits is not None else v
    return value


def ensure_writable(out_dir: Path) -> None:
    """Create ``out_dir`` and prove it is writable now, not after hours of work when the first file is written."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / ".semavoid_write_check"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(
            f"cannot write to the output directory {out_dir} ({exc.strerror or exc}); "
            "set hydra.run.dir (or paths.output_dir) to a writable folder"
        ) from None


def require(module: str, purpose: str) -> ModuleType:
    """Import the optional ``module`` (a key of :data:`OPTIONAL`, or one of its submodules) for ``purpose``.

    Raises:
        MissingResourceError: it is not installed; the one-line message names the extra that installs it.
    """
    dist, extra = OPTIONAL[next(k for k in OPTIONAL if module == k or module.startswith(f"{k}."))]
    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingResourceError(f'{purpose} needs {dist}: pip install "semavoid[{extra}]"') from None
