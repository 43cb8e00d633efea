"""Optional probes on the reconstructions, run when the user has the models: a person detector (ultralytics YOLO,
as the paper's Table 1) and person re-identification (the paper's Table 2, :mod:`~semavoid.privacy.reid_probe`)."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from ..errors import ConfigError
from ..utils import require

__all__ = ["mask_boxes", "box_iou", "person_detection_probe", "check_probes", "YoloPersons"]

PROBES = ("yolo", "reid")


def check_probes(probes: Sequence[str], yolo_weights: str, source: str = "synthetic") -> None:
    """Fail before any training when a requested probe cannot run."""
    for p in probes:
        if p not in PROBES:
            raise ConfigError(f"unknown probe {p!r}; available: {list(PROBES)}")
    if "reid" in probes and source != "prw":
        raise ConfigError("the reid probe needs identities: benchmark.source=prw with benchmark.prw_root=<PRW folder>")
    if "yolo" in probes:
        require("ultralytics", "the yolo probe")
        if not yolo_weights:
            raise ConfigError("the yolo probe needs benchmark.yolo_weights=<yolov8 detection weights, e.g. yolov8x.pt>")


def mask_boxes(mask: np.ndarray, min_area: int = 16) -> np.ndarray:
    """``(K,4)`` x0,y0,x1,y1 boxes of the connected components of a bool mask (the ground-truth persons)."""
    n, _, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    boxes = [(x, y, x + w, y + h) for x, y, w, h, area in stats[1:n] if area >= min_area]
    return np.array(boxes, np.float64).reshape(-1, 4)


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU ``(N,M)`` of x0,y0,x1,y1 boxes ``a (N,4)`` and ``b (M,4)``."""
    x0, y0 = np.maximum(a[:, None, 0], b[None, :, 0]), np.maximum(a[:, None, 1], b[None, :, 1])
    x1, y1 = np.minimum(a[:, None, 2], b[None, :, 2]), np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
    area = lambda r: (r[:, 2] - r[:, 0]) * (r[:, 3] - r[:, 1])  # noqa: E731
    return inter / (area(a)[:, None] + area(b)[None, :] - inter + 1e-9)


class YoloPersons:
    """An ultralytics detection model as ``image (H,W,3) uint8 RGB -> (K,4) x0,y0,x1,y1`` person boxes.

    Args:
        weights: an ultralytics detection model file (e.g. ``yolov8x.pt``; see :func:`~semavoid.masks.yolo.load_yolo`).
        confidence: detection threshold. cpu_nms_fallback: see :func:`~semavoid.masks.yolo.ensure_torchvision`.
        device: where it runs.
    """

    def __init__(self, weights: str, confidence: float = 0.25, cpu_nms_fallback: bool = False, device: str = "cpu"):
        from ..masks.yolo import load_yolo

        self.model, ids, self.untrained = load_yolo(weights, "detect", cpu_nms_fallback)
        self.confidence, self.device = float(confidence), device
        if "person" not in ids:
            raise ConfigError(f"{weights} has no 'person' class (its classes: {list(ids)[:10]})")
        self.person = [ids["person"]]

    def __call__(self, image: np.ndarray) -> np.ndarray:
        """Person boxes ``(K,4)`` of one RGB image."""
        bgr = np.ascontiguousarray(image[..., ::-1])  # ultralytics reads numpy arrays as OpenCV BGR
        res = self.model.predict(bgr, conf=self.confidence, classes=self.person, verbose=False, device=self.device)[0]
        return res.boxes.xyxy.cpu().numpy() if res.boxes is not None else np.zeros((0, 4))


def person_detection_probe(
    images: Sequence[np.ndarray],
    masks: Sequence[np.ndarray],
    detector: YoloPersons,
    gt_boxes: Sequence[np.ndarray] | None = None,
) -> dict[str, float]:
    """Precision and recall (IoU >= 0.5, greedy) of YOLO ``person`` boxes against the ground-truth boxes.

    Args:
        images: ``(H,W,3)`` uint8 RGB (originals or reconstructions). masks: bool ``(H,W)`` each.
        detector: the person detector.
        gt_boxes: ``(K,4)`` per image when the dataset has boxes (PRW); otherwise the masks' connected components.
    """
    tp = n_pred = n_gt = 0
    for i, (image, mask) in enumerate(zip(images, masks)):
        gt = mask_boxes(mask) if gt_boxes is None else gt_boxes[i]
        pred = detector(image)
        n_pred, n_gt = n_pred + len(pred), n_gt + len(gt)
        if len(pred) and len(gt):
            iou, used = box_iou(pred, gt), set()
            for i in np.argsort(-iou.max(1)):
                j = int(iou[i].argmax())
                if iou[i, j] >= 0.5 and j not in used:
                    used.add(j)
                    tp += 1
    return {"precision": tp / n_pred if n_pred else float("nan"), "recall": tp / n_gt if n_gt else float("nan")}
