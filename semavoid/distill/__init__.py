"""Distillation: the LightningModule and its learning-rate schedule."""

from .module import DistillationModule, init_student_from_teacher
from .schedule import WarmupPlateau

__all__ = ["DistillationModule", "WarmupPlateau", "init_student_from_teacher"]
