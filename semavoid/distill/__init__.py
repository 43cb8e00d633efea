"""Distillation: the LightningModule and its learning-rate schedule."""

from .checkpoint_io import AtomicCheckpointIO
from .module import DistillationModule, init_student_from_teacher
from .schedule import WarmupPlateau

__all__ = ["AtomicCheckpointIO", "DistillationModule", "WarmupPlateau", "init_student_from_teacher"]
