"""Exceptions that the command-line tools report as one readable message (no traceback)."""

from __future__ import annotations

__all__ = ["SemavoidError", "ConfigError", "MissingResourceError", "DataError"]


class SemavoidError(Exception):
    """Base of every error semavoid raises on purpose; its message says what is wrong and what to do."""


class ConfigError(SemavoidError, ValueError):
    """A configuration value is unknown, misspelt or out of range."""


class MissingResourceError(SemavoidError, FileNotFoundError):
    """A weight file, dataset or annotation file is not where it should be."""


class DataError(SemavoidError, RuntimeError):
    """Input data is unusable (corrupt, wrong format, nothing left after filtering)."""
