"""The PRW (Person Re-identification in the Wild) layout: full frames with identity-labelled person boxes.

::

    PRW/frames/c1s1_000151.jpg ...            full scene frames (camera c1, sequence s1)
    PRW/annotations/c1s1_000151.jpg.mat       per frame: rows [id, x, y, w, h] (id -2: a person of unknown identity)
    PRW/frame_test.mat                        img_index_test: the test frames' names (without extension)
    PRW/query_info.txt                        one query per line: id x y w h frame

Queries and gallery are the test split's: every query box, and every identity-labelled box of the test frames.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import DataError, MissingResourceError
from ..utils import require

__all__ = ["PersonBox", "PRW", "read_prw", "camera_of"]

ANNOTATION_KEYS = ("box_new", "anno_file", "anno_previous")  # the key varies between PRW's .mat files
LAYOUT = "PRW/{frames/, annotations/<frame>.jpg.mat, frame_test.mat, query_info.txt}"


@dataclass(frozen=True)
class PersonBox:
    """One person in one frame: ``box`` is ``(x0, y0, x1, y1)`` in the frame's pixels."""

    frame: str
    box: tuple[float, float, float, float]
    pid: int
    cam: int


@dataclass
class PRW:
    """The test split: ``queries``, ``gallery`` (identity-labelled boxes), every box per frame, and the frames."""

    root: Path
    queries: list[PersonBox]
    gallery: list[PersonBox]
    boxes: dict[str, list[PersonBox]] = field(default_factory=dict)

    def frame_path(self, frame: str) -> Path:
        """Where a frame's image is."""
        return self.root / "frames" / frame


def camera_of(frame: str) -> int:
    """PRW's camera index from a frame name (``c3s2_012345.jpg`` -> 3); 0 when the name has none."""
    m = re.match(r"c(\d+)", Path(frame).name)
    return int(m.group(1)) if m else 0


def _loadmat(path: Path) -> dict:
    loadmat = require("scipy.io", "reading PRW's .mat annotations").loadmat
    if not path.is_file():
        raise MissingResourceError(f"{path} not found; the PRW layout is {LAYOUT}")
    try:
        return loadmat(str(path))
    except Exception as exc:  # scipy raises several types for a damaged file
        raise DataError(f"cannot read {path}: {exc}") from None


def _frame_boxes(root: Path, frame: str) -> list[PersonBox]:
    mat = _loadmat(root / "annotations" / f"{frame}.mat")
    key = next((k for k in ANNOTATION_KEYS if k in mat), None)
    if key is None:
        raise DataError(f"{root / 'annotations' / (frame + '.mat')} has none of the keys {ANNOTATION_KEYS}")
    rows = np.asarray(mat[key], np.float64).reshape(-1, 5)
    cam = camera_of(frame)
    return [PersonBox(frame, (x, y, x + w, y + h), int(pid), cam) for pid, x, y, w, h in rows]


def _names(value: np.ndarray) -> list[str]:
    # a MATLAB cell array of strings loads as nested object arrays
    flat = np.asarray(value, dtype=object).ravel()
    return [str(np.asarray(v).ravel()[0]) if not isinstance(v, str) else v for v in flat]


def read_prw(root: str | Path, max_frames: int = 0, query_frames: int = 0) -> PRW:
    """Read PRW's test split: queries from ``query_info.txt``, the gallery from the test frames' annotations.

    Args:
        root: the PRW folder.
        max_frames: read only the first this many test frames for the gallery (0: all), plus the query frames kept.
        query_frames: keep the queries of this many frames (0: all), spread evenly over the sorted frame names so
            that every camera is represented.
    """
    root = Path(root)
    info = root / "query_info.txt"
    if not info.is_file():
        raise MissingResourceError(f"{info} not found; the PRW layout is {LAYOUT} (PRW is downloaded by its users)")
    queries = []
    for n, line in enumerate(info.read_text().splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != 6:
            raise DataError(f"{info}:{n}: expected 'id x y w h frame', got {line!r}")
        pid, x, y, w, h = (float(v) for v in parts[:5])
        frame = parts[5] if Path(parts[5]).suffix else parts[5] + ".jpg"
        queries.append(PersonBox(frame, (x, y, x + w, y + h), int(pid), camera_of(frame)))
    if query_frames:
        names = sorted({q.frame for q in queries})
        keep = {names[int(i)] for i in np.unique(np.linspace(0, len(names) - 1, min(query_frames, len(names))).round())}
        queries = [q for q in queries if q.frame in keep]
    frames = [f if Path(f).suffix else f + ".jpg" for f in _names(_loadmat(root / "frame_test.mat")["img_index_test"])]
    if max_frames:
        frames = frames[:max_frames]
    wanted = list(dict.fromkeys(frames + [q.frame for q in queries]))
    boxes = {f: _frame_boxes(root, f) for f in wanted}
    gallery = [b for f in wanted for b in boxes[f] if b.pid >= 0]
    missing = [f for f in wanted if not (root / "frames" / f).is_file()]
    if missing:
        raise MissingResourceError(f"{len(missing)} PRW frame(s) missing under {root / 'frames'}, e.g. {missing[0]}")
    return PRW(root, queries, gallery, boxes)
