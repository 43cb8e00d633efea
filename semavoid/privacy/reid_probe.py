"""The re-identification probe of the privacy audit: PRW frames as the audited images, their query persons cropped
from each reconstruction (by ground-truth box or by a YOLO detection) and ranked against the original gallery."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import ConfigError, DataError
from ..io.images import file_source, load_rgb, square_box, square_crop
from .config import ReidConfig
from .probes import box_iou
from .prw import PRW, PersonBox
from .reid_ranking import ReidEmbedder, crop_box, rank_accuracy

__all__ = ["ReidProbe", "prw_split"]

log = logging.getLogger("semavoid.eval")


def prw_split(
    prw: PRW, num_audit: int, size: int, min_visible: float, full_frames: bool = False
) -> list[dict[str, Any]]:
    """Records of ``num_audit`` frames holding queries (0: all of them): their person-box masks, ``boxes`` (every
    person's box, ``(K,4)``) and ``queries`` as ``(PersonBox, box)``. ``read_prw(..., query_frames=num_audit)``
    spreads those frames over the cameras.

    Frames are centre-cropped to ``size`` x ``size`` (boxes cut below ``min_visible`` of their area are dropped), or
    with ``full_frames`` kept whole at their native pixels (boxes clipped to the frame, every query kept).
    """
    frames = sorted({q.frame for q in prw.queries})
    frames = frames[:num_audit] if num_audit else frames
    by_frame: dict[str, list[PersonBox]] = {}
    for q in prw.queries:
        by_frame.setdefault(q.frame, []).append(q)
    out, dropped = [], 0
    for f in frames:
        path = prw.frame_path(f)
        image = load_rgb(path)
        h, w = image.shape[:2]
        mask = np.zeros((h, w), bool)

        boxes = []
        for b in prw.boxes[f]:  # PRW has boxes, not outlines: the class mask is their union
            x0, y0, x1, y1 = (int(round(v)) for v in b.box)
            mask[max(0, y0) : max(0, y1), max(0, x0) : max(0, x1)] = True
            box, visible = _place(b.box, h, w, size, full_frames)
            if visible >= min_visible:
                boxes.append(box)
        queries = []
        for q in by_frame[f]:
            box, visible = _place(q.box, h, w, size, full_frames)  # visible: of the part inside the frame
            if visible >= min_visible:
                queries.append((q, box))
            else:
                dropped += 1
        if not full_frames:
            image, mask = square_crop(image, size, mask)
        out.append({"name": f"prw/{f}", "source": file_source(path), "image": image, "path": path, "mask": mask,
                    "queries": queries, "boxes": np.array(boxes, np.float64).reshape(-1, 4)})  # fmt: skip
    if dropped:
        log.info("privacy reid: %d query box(es) mostly outside the %dx%d crop were dropped", dropped, size, size)
    if not any(r["queries"] for r in out):
        raise DataError(f"no PRW query survives the {size}x{size} crop (min_visible={min_visible})")
    return out


def _place(box: Sequence[float], h: int, w: int, size: int, full: bool) -> tuple[tuple[float, ...], float]:
    """A box in the audited image (the whole frame, or its square crop) and the fraction of it kept there."""
    return (_clip(box, h, w), 1.0) if full else square_box(_clip(box, h, w), h, w, size)


def _clip(box: Sequence[float], h: int, w: int) -> tuple[float, float, float, float]:
    return (max(0.0, box[0]), max(0.0, box[1]), min(float(w), box[2]), min(float(h), box[3]))


class ReidProbe:
    """Rank-k and mAP of the audited frames' queries, cropped from any version of those frames, against the
    gallery of original crops (embedded once).

    Args:
        conf: the model and protocol. prw: the PRW test split. yolo: a callable ``image -> (K,4)`` person boxes, needed
            for ``boxes: [yolo]``.
    """

    def __init__(self, conf: ReidConfig, prw: PRW, yolo: Any = None):
        bad = [b for b in conf.boxes if b not in ("gt", "yolo")]
        if bad or not conf.boxes:
            raise ConfigError(f"benchmark.reid.boxes must be a non-empty list of gt and yolo, got {list(conf.boxes)}")
        if "yolo" in conf.boxes and yolo is None:
            raise ConfigError("benchmark.reid.boxes=[yolo] needs benchmark.yolo_weights=<ultralytics weights>")
        self.conf, self.yolo = conf, yolo
        self.embedder = ReidEmbedder(conf.backend, conf.model, conf.weights, conf.crop_size, conf.device,
                                     conf.batch_size)  # fmt: skip
        self.prw = prw
        crops, kept = [], []
        frames = {}
        for b in self.prw.gallery:
            if b.frame not in frames:
                frames = {b.frame: load_rgb(self.prw.frame_path(b.frame))}  # gallery boxes come grouped by frame
            c = crop_box(frames[b.frame], b.box)
            if c is not None:
                crops.append(c)
                kept.append(b)
        if not kept:
            raise DataError(f"the PRW gallery under {prw.root} has no usable person box")
        self.gallery, self.gallery_boxes = self.embedder(crops), kept
        log.info("privacy reid: gallery of %d crops from %d frames", len(kept), len({b.frame for b in kept}))

    def evaluate(self, images: Sequence[np.ndarray], records: Sequence[dict], boxes: str) -> dict[str, float]:
        """Rank-k (%), mAP (%) and counts for the queries of ``records``, cropped from ``images`` (same order)."""
        crops, queries = [], []
        for image, rec in zip(images, records):
            detected = self.yolo(image) if boxes == "yolo" else None
            for q, box in rec["queries"]:
                if detected is not None:  # the attacker's own detection that best covers the person, if any
                    iou = box_iou(np.asarray([box]), detected)[0] if len(detected) else np.zeros(0)
                    box = detected[int(iou.argmax())] if len(iou) and iou.max() >= 0.5 else None
                crops.append(None if box is None else crop_box(image, box, min_side=2))
                queries.append(q)
        emb = self.embedder([c for c in crops if c is not None])
        q_emb = np.full((len(crops), self.gallery.shape[1]), np.nan, np.float32)
        if len(emb):
            q_emb[[i for i, c in enumerate(crops) if c is not None]] = emb
        g = self.gallery_boxes
        res = rank_accuracy(
            q_emb, [q.pid for q in queries], [q.cam for q in queries], [q.frame for q in queries], self.gallery,
            [b.pid for b in g], [b.cam for b in g], [b.frame for b in g], cross_camera=self.conf.cross_camera,
        )  # fmt: skip
        return res | {"queries_not_found": float(sum(c is None for c in crops))}
