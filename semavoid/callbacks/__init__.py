"""Lightning callbacks: avoidance rates and keypoint overlays during validation."""

from .avoidance import AvoidanceRate
from .overlays import KeypointOverlays, render_overlays

__all__ = ["AvoidanceRate", "KeypointOverlays", "render_overlays"]
