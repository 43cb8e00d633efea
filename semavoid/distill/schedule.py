"""The paper's learning-rate schedule: linear warm-up by steps, then halving on a plateau counted in validations;
optionally a cosine decay to ``min_lr`` by a given step (for short runs)."""

from __future__ import annotations

import math

from torch.optim import Optimizer
from torch.optim.lr_scheduler import LRScheduler

__all__ = ["WarmupPlateau"]


class WarmupPlateau(LRScheduler):
    """``lr(step) = scale * warmup(step) * decay(step)``, stepped once per optimizer step.

    ``warmup`` rises linearly from ``start_lr`` at step 0 to the optimizer's lr at ``warmup_steps``, then stays at 1.
    ``scale`` starts at 1 and is multiplied by ``factor`` when :meth:`report` has seen ``patience`` consecutive
    validations without improvement (the paper: "halve the learning rate if no improvement is observed for 30
    consecutive validation runs"). Unlike ``torch.optim.lr_scheduler.ReduceLROnPlateau`` it reduces *at* the
    ``patience``-th stale validation, not after ``patience + 1``, and it counts validations, not scheduler steps,
    whatever the validation interval. Improvement means ``value < best * (1 - threshold)`` (``value < best`` for a
    non-positive best). ``decay`` is 1 unless ``decay_steps`` is set: then it falls from 1 at the end of the warm-up
    to 0 at step ``decay_steps`` along half a cosine (a short run ends at its lowest lr instead of mid-stride; the paper
    has no decay). The whole state (step, scale, best, stale count) is in ``state_dict`` for resuming.

    Args:
        optimizer: the optimizer (its ``lr`` is the peak).
        warmup_steps: steps of the linear warm-up (0 for none).
        start_lr: lr at step 0.
        factor: multiplier on a plateau, in (0, 1).
        patience: stale validations that trigger a reduction (>= 1).
        threshold: relative improvement that counts.
        min_lr: the lr never goes below this.
        decay_steps: the step at which the cosine decay reaches 0 (0: no decay); more than ``warmup_steps``.
    """

    def __init__(
        self,
        optimizer: Optimizer,
        warmup_steps: int = 500,
        start_lr: float = 1e-9,
        factor: float = 0.5,
        patience: int = 30,
        threshold: float = 1e-4,
        min_lr: float = 0.0,
        decay_steps: int = 0,
    ):
        if not 0 < factor < 1:
            raise ValueError(f"factor must be in (0, 1), got {factor}")
        if patience < 1:
            raise ValueError(f"patience must be >= 1 validation, got {patience}")
        if warmup_steps < 0:
            raise ValueError(f"warmup_steps must be >= 0, got {warmup_steps}")
        if decay_steps and decay_steps <= warmup_steps:
            raise ValueError(f"decay_steps ({decay_steps}) must be 0 (no decay) or > warmup_steps ({warmup_steps})")
        self.decay_steps = int(decay_steps)
        self.warmup_steps, self.start_lr = int(warmup_steps), float(start_lr)
        self.factor, self.patience, self.threshold, self.min_lr = float(factor), int(patience), float(threshold), min_lr
        self.scale = 1.0
        self.best = math.inf
        self.num_stale = 0
        self.num_reports = 0
        self.reductions: list[int] = []  # validation counts at which the lr was reduced
        super().__init__(optimizer)

    def _warmup(self, base_lr: float) -> float:
        step = self.last_epoch
        if self.warmup_steps == 0 or step >= self.warmup_steps:
            return base_lr
        return self.start_lr + (base_lr - self.start_lr) * step / self.warmup_steps

    def _decay(self) -> float:
        if not self.decay_steps:
            return 1.0
        t = min(max(self.last_epoch - self.warmup_steps, 0) / (self.decay_steps - self.warmup_steps), 1.0)
        return 0.5 * (1.0 + math.cos(math.pi * t))

    def get_lr(self) -> list[float]:
        return [max(self._warmup(b) * self.scale * self._decay(), self.min_lr) for b in self.base_lrs]

    def report(self, value: float) -> bool:
        """Record one validation result; returns True if this validation reduced the lr."""
        self.num_reports += 1
        if not math.isfinite(value):
            improved = False
        elif self.best > 0:
            improved = value < self.best * (1 - self.threshold)
        else:
            improved = value < self.best
        if improved:
            self.best, self.num_stale = float(value), 0
            return False
        self.num_stale += 1
        if self.num_stale < self.patience:
            return False
        self.scale *= self.factor
        self.num_stale = 0
        self.reductions.append(self.num_reports)
        for group, lr in zip(self.optimizer.param_groups, self.get_lr()):
            group["lr"] = lr
        return True
