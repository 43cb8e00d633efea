"""Whole runs as library functions: :func:`train` (what ``semavoid`` runs) and :func:`evaluate` (``semavoid-eval``).

Each takes a config composed with Hydra (the CLIs, or ``hydra.compose`` on the ``semavoid.conf`` module) and returns
its results; the CLIs only compose, call and report errors. Each loads on first use, so a training run does not load
the benchmarks of ``semavoid-eval`` (nor ``semavoid-eval`` the trainer).
"""

from __future__ import annotations

import importlib
import sys
from types import ModuleType
from typing import TYPE_CHECKING, Any

__all__ = ["train", "evaluate"]


class _Package(ModuleType):
    """This package, where ``train`` and ``evaluate`` always name the functions.

    The import system sets a submodule as an attribute of its package when it first loads it, which would make
    ``semavoid.pipelines.train`` the module once ``semavoid.pipelines.train`` was imported directly.
    """

    def __setattr__(self, name: str, value: Any) -> None:
        if name in __all__ and isinstance(value, ModuleType):
            return  # the submodule stays in sys.modules; the name is left to __getattr__
        super().__setattr__(name, value)


def __getattr__(name: str) -> Any:
    if name not in __all__:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{name}", __name__), name)
    globals()[name] = value  # cache: later lookups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


sys.modules[__name__].__class__ = _Package

if TYPE_CHECKING:
    from .evaluate import evaluate
    from .train import train
