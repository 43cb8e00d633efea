"""Lightning callbacks: avoidance rates and keypoint overlays during validation, the held-out summary of
``trainer.test``, the detectors' precision."""

from .avoidance import AvoidanceRate
from .held_out import HeldOutSummary
from .overlays import KeypointOverlays, render_overlays
from .precision import DetectorPrecision, autocast_dtype_for

__all__ = [
    "AvoidanceRate", "DetectorPrecision", "HeldOutSummary", "KeypointOverlays", "autocast_dtype_for", "render_overlays",
]  # fmt: skip
