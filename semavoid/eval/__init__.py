"""Evaluation: avoidance metrics and the held-out summary."""

from .avoidance import AvoidanceAccumulator, avoidance_batch_stats, evaluate_avoidance

__all__ = ["AvoidanceAccumulator", "avoidance_batch_stats", "evaluate_avoidance"]
