"""The allowed values of the training config's choice keys, as Enums: Hydra refuses any other value while it
composes (``expected one of [linear, log]``), and the sections parse strings given in Python with :meth:`Choice.parse`.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Any

from ..errors import ConfigError

__all__ = ["Choice", "MassForm", "NonfiniteTeacher", "DescriptorDistance", "StudentInit", "Trainable"]


class Choice(StrEnum):
    """A config key's allowed values; members compare equal to their strings (``MassForm.log == "log"``)."""

    @classmethod
    def parse(cls, value: Any, key: str) -> Any:
        """``value`` as a member, or :class:`ConfigError` naming ``key`` and the allowed values."""
        try:
            return cls(value)
        except ValueError:
            raise ConfigError(f"{key} must be one of {[m.value for m in cls]}, got {value!r}") from None


class MassForm(Choice):
    linear = "linear"
    log = "log"


class NonfiniteTeacher(Choice):
    skip_step = "skip_step"
    skip_image = "skip_image"


class DescriptorDistance(Choice):
    cosine = "cosine"
    l2 = "l2"


class StudentInit(Choice):
    teacher = "teacher"
    scratch = "scratch"


class Trainable(Choice):
    all = "all"
    detection_head = "detection_head"
