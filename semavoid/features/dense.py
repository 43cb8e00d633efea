"""Any semavoid detector (teacher, trained student, demo models, DeDoDe-L) as a feature method."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from ..detectors import Detector, build_detector
from ..errors import ConfigError
from ..io.weights import state_sha1
from ..keypoints import SELECTIONS, select_keypoints
from ..refine import REFINEMENTS, refine_keypoints
from .base import FeatureMethod, Features, register_features
from .descriptors import OwnDescriptor, build_descriptor

__all__ = ["DetectorFeatures"]


@register_features("detector")
class DetectorFeatures(FeatureMethod):
    """Top-k keypoints of a dense detector (the same :func:`~semavoid.keypoints.select_keypoints` as training)
    described by a :mod:`~semavoid.features.descriptors` descriptor.

    ``selection="dedode"`` ranks pixels as DeDoDe does (softmax re-weighted by the inverse square root of its local
    density, kornia's ``DeDoDe.detect``) and always fills the budget; ``"nms"`` takes the top logits after an NMS,
    which can leave fewer than ``max_keypoints`` local maxima on a large budget.

    Args:
        detector: a built :class:`~semavoid.detectors.Detector`, anything :func:`~semavoid.load_detector` takes
            (``"demo-student"``, ``"student.pt"``, ``"L-upright"``), or a detector config, e.g.
            ``{name: dedode_l, weights: L-upright}`` or ``{name: tiny_cnn, weights: outputs/demo/.../student.pt}``
            (a Lightning checkpoint works too).
        descriptor: ``{name: dedode, weights: B-upright}``, ``{name: sift, size: 12}``, ``{name: own}`` (the
            detector's own descriptors, DISK/ALIKED/XFeat/SuperPoint, from the same pass) or ``{name: none}``.
        max_keypoints: budget.
        selection: ``"nms"`` (default) or ``"dedode"``.
        nms: odd NMS window (0 for none); ``None``: 3 with ``selection="nms"``, none with ``"dedode"`` (which
            takes no NMS).
        border: pixels at the border without keypoints.
        device: where the detector runs.
        logit_threshold: keypoints whose logit is not above it are dropped (``None``: none, the budget is filled);
            only with ``selection="nms"``. For a detector whose logits are log-probabilities (SuperPoint) a heatmap
            threshold ``p`` is ``log p``.
        refine: subpixel refinement of the chosen pixels over the logits around them (:mod:`semavoid.refine`):
            ``"none"`` (whole pixels), ``"quadratic"`` (the vertex of a 3x3 quadratic fit) or ``"softargmax"``
            (the softmax-weighted mean of the 3x3 window); the descriptor is sampled at the refined positions.
    """

    def __init__(
        self,
        detector: Mapping[str, Any] | Detector | str,
        descriptor: Mapping[str, Any] | None = None,
        max_keypoints: int = 2048,
        nms: int | None = None,
        border: int = 0,
        device: str = "cpu",
        selection: str = "nms",
        logit_threshold: float | None = None,
        refine: str = "none",
    ):
        super().__init__(max_keypoints)
        if refine not in REFINEMENTS:
            raise ConfigError(f"refine must be one of {list(REFINEMENTS)}, got {refine!r}")
        self.refine = str(refine)
        if selection not in SELECTIONS:
            raise ConfigError(f"selection must be one of {list(SELECTIONS)}, got {selection!r}")
        if logit_threshold is not None and selection != "nms":
            raise ConfigError("logit_threshold applies to logits: use it with selection=nms (dedode ranks otherwise)")
        self.logit_threshold = None if logit_threshold is None else float(logit_threshold)
        if nms is None:
            nms = 0 if selection == "dedode" else 3
        if selection == "dedode" and int(nms) > 1:
            raise ConfigError(f"selection=dedode takes no NMS (it spreads keypoints by density): set nms=0, got {nms}")
        self.selection = str(selection)
        self.device = torch.device(device)
        if isinstance(detector, str):
            from ..detectors.loading import load_detector

            detector = load_detector(detector)
        if isinstance(detector, Detector):  # already built (e.g. by semavoid.load_detector)
            self.detector = detector.eval().to(self.device)
        else:
            if str(detector.get("weights")) == "???":
                raise ConfigError("set the detector's weights: features.detector.weights=<student.pt or checkpoint>")
            self.detector = build_detector(detector).eval().to(self.device)
        self.descriptor = build_descriptor(descriptor, device=device)
        if isinstance(self.descriptor, OwnDescriptor):  # the detector's own dense descriptors, same pass
            self.descriptor.bind(self.detector)
        self._weights_sha1 = state_sha1(self.detector)
        self.nms, self.border = int(nms), int(border)

    def extract(self, image: np.ndarray, exclude: np.ndarray | None = None) -> Features:
        return self.extract_batch([image], None if exclude is None else [exclude])[0]

    @torch.no_grad()
    def extract_batch(self, images: list[np.ndarray], excludes: list[np.ndarray] | None = None) -> list[Features]:
        """Features of same-size images ``(H,W,3)`` uint8 in one detector pass; ``excludes``: bool ``(H,W)`` each."""
        x = torch.from_numpy(np.stack(images)).to(self.device).permute(0, 3, 1, 2).float() / 255
        ex = None if excludes is None else torch.from_numpy(np.stack(excludes).astype(bool)).to(self.device)
        own = isinstance(self.descriptor, OwnDescriptor)
        logits, dense = self.detector.dense(x) if own else (self.detector(x), None)
        kps, scs = select_keypoints(
            logits, self.max_keypoints, nms=self.nms, border=self.border, exclude=ex, selection=self.selection
        )
        # after the ranking, so scores and the top-k prefix stay the selected pixels'; each keypoint keeps its pixel
        kps = refine_keypoints(logits, kps, self.refine)
        out = []
        for i, (image, kp, sc) in enumerate(zip(images, kps, scs)):
            ok = torch.isfinite(sc)
            if self.logit_threshold is not None:
                ok &= sc > self.logit_threshold
            kp, sc = kp[ok].cpu().numpy(), sc[ok].cpu().numpy()
            desc, kept = self.descriptor.describe_dense(dense[i], kp) if own else self.descriptor.describe(image, kp)
            out.append(
                Features(kp[kept].astype(np.float32), sc[kept].astype(np.float32), np.ascontiguousarray(desc[:, kept]))
            )
        return out

    def identity_value(self, name: str, value: Any) -> Any:
        if name == "descriptor":  # the built descriptor's identity: its weights' digest, the options it resolved
            return self.descriptor.identity()
        if name == "nms":  # None stands for the selection's default
            return self.nms
        return super().identity_value(name, value)

    def identity_extra(self) -> dict[str, Any]:
        return {"weights_sha1": self._weights_sha1}
