"""Optional probes on the reconstructions, run when the user has the models: a person detector (ultralytics YOLO,
as the paper's Table 4). Person re-identification (the paper's Table 5, torchreid OSNet on PRW) is not here yet."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from ..errors import ConfigError, MissingResourceError

__all__ = ["mask_boxes", "person_detection_probe", "check_probes"]

PROBES = ("yolo",)


def check_probes(probes: Sequence[str], yolo_weights: str) -> None:
    """Fail before any training when a requested probe cannot run."""
    for p in probes:
        if p == "reid":
            raise ConfigError(
                "the person re-identification probe (torchreid OSNet on PRW, the paper's Table 5) is not implemented "
                "yet; the available probes are: " + ", ".join(PROBES)
            )
        if p not in PROBES:
            raise ConfigError(f"unknown probe {p!r}; available: {list(PROBES)}")
    if "yolo" in probes:
        try:
            import ultralytics  # noqa: F401
        except ImportError:
            raise MissingResourceError('the yolo probe needs ultralytics: pip install "semavoid[seg]"') from None
        if not yolo_weights:
            raise ConfigError("the yolo probe needs benchmark.yolo_weights=<yolov8 detection weights, e.g. yolov8x.pt>")


def mask_boxes(mask: np.ndarray, min_area: int = 16) -> np.ndarray:
    """``(K,4)`` x0,y0,x1,y1 boxes of the connected components of a bool mask (the ground-truth persons)."""
    n, _, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    boxes = [(x, y, x + w, y + h) for x, y, w, h, area in stats[1:n] if area >= min_area]
    return np.array(boxes, np.float64).reshape(-1, 4)


def _iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    x0, y0 = np.maximum(a[:, None, 0], b[None, :, 0]), np.maximum(a[:, None, 1], b[None, :, 1])
    x1, y1 = np.minimum(a[:, None, 2], b[None, :, 2]), np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
    area = lambda r: (r[:, 2] - r[:, 0]) * (r[:, 3] - r[:, 1])  # noqa: E731
    return inter / (area(a)[:, None] + area(b)[None, :] - inter + 1e-9)


def person_detection_probe(
    images: Sequence[np.ndarray], masks: Sequence[np.ndarray], weights: str, confidence: float = 0.25
) -> dict[str, float]:
    """Precision and recall (IoU >= 0.5, greedy) of YOLO ``person`` boxes against the masks' component boxes.

    Args:
        images: ``(H,W,3)`` uint8 RGB (originals or reconstructions). masks: bool ``(H,W)`` each.
        weights: an ultralytics detection model file. confidence: detection threshold.
    """
    from ultralytics import YOLO

    model = YOLO(weights)
    person = [k for k, v in model.names.items() if v == "person"]
    tp = n_pred = n_gt = 0
    for image, mask in zip(images, masks):
        gt = mask_boxes(mask)
        res = model.predict(image[..., ::-1], conf=confidence, classes=person, verbose=False)[0]
        pred = res.boxes.xyxy.cpu().numpy() if res.boxes is not None else np.zeros((0, 4))
        n_pred, n_gt = n_pred + len(pred), n_gt + len(gt)
        if len(pred) and len(gt):
            iou, used = _iou(pred, gt), set()
            for i in np.argsort(-iou.max(1)):
                j = int(iou[i].argmax())
                if iou[i, j] >= 0.5 and j not in used:
                    used.add(j)
                    tp += 1
    return {"precision": tp / n_pred if n_pred else float("nan"), "recall": tp / n_gt if n_gt else float("nan")}
