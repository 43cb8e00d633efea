"""Pictures drawn with OpenCV: keypoint overlays with tinted masks, and line plots (avoidance curves)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import cv2
import numpy as np
from torch import Tensor

__all__ = ["draw_keypoints", "overlay_grid", "line_plot"]

_COLOURS = [(214, 39, 40), (31, 119, 180), (44, 160, 44), (255, 127, 14), (148, 103, 189), (140, 86, 75)]


def _to_uint8(image: Tensor | np.ndarray) -> np.ndarray:
    a = image.detach().cpu().numpy() if isinstance(image, Tensor) else np.asarray(image)
    if a.ndim == 3 and a.shape[0] == 3:
        a = a.transpose(1, 2, 0)
    return np.ascontiguousarray((np.clip(a, 0, 1) * 255).astype(np.uint8))


def draw_keypoints(
    image: Tensor | np.ndarray,
    keypoints: Tensor | np.ndarray,
    mask: Tensor | np.ndarray | None = None,
    colour: tuple[int, int, int] = (255, 255, 0),
    scale: int = 2,
) -> np.ndarray:
    """RGB uint8 picture of ``image`` ``(3,H,W)``/``(H,W,3)`` in [0,1], the mask tinted red, keypoints ``(K,2)``
    (x, y) as circles; upscaled ``scale`` times so small images stay legible."""
    rgb = _to_uint8(image)
    if mask is not None:
        m = (mask.detach().cpu().numpy() if isinstance(mask, Tensor) else np.asarray(mask)).astype(bool)
        rgb[m] = (0.55 * rgb[m] + 0.45 * np.array([255, 0, 0])).astype(np.uint8)
    rgb = cv2.resize(rgb, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    kps = keypoints.detach().cpu().numpy() if isinstance(keypoints, Tensor) else np.asarray(keypoints)
    for x, y in kps.reshape(-1, 2):
        if np.isfinite(x) and np.isfinite(y):
            c = (int(round((x + 0.5) * scale)), int(round((y + 0.5) * scale)))
            cv2.circle(rgb, c, max(scale + 1, 2), (0, 0, 0), -1, cv2.LINE_AA)
            cv2.circle(rgb, c, max(scale, 1), colour, -1, cv2.LINE_AA)
    return rgb


def overlay_grid(rows: Sequence[Sequence[np.ndarray]], titles: Sequence[str] = (), pad: int = 4) -> np.ndarray:
    """Stack RGB tiles in rows (all tiles the same size) with optional column titles above."""
    tile_h, tile_w = rows[0][0].shape[:2]
    n_cols = max(len(r) for r in rows)
    head = 22 if titles else 0
    out = np.full((head + len(rows) * (tile_h + pad) + pad, n_cols * (tile_w + pad) + pad, 3), 255, np.uint8)
    for j, t in enumerate(titles):
        cv2.putText(out, t, (pad + j * (tile_w + pad), 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    for i, row in enumerate(rows):
        for j, tile in enumerate(row):
            y, x = head + pad + i * (tile_h + pad), pad + j * (tile_w + pad)
            out[y : y + tile_h, x : x + tile_w] = tile
    return out


def line_plot(
    series: Mapping[str, tuple[Sequence[float], Sequence[float]]],
    *,
    title: str = "",
    xlabel: str = "",
    ylabel: str = "",
    size: tuple[int, int] = (640, 420),
    log_x: bool = True,
) -> np.ndarray:
    """RGB uint8 line plot of ``{label: (xs, ys)}`` with axes, ticks and a legend."""
    w, h = size
    left, right, top, bottom = 70, 20, 36, 50
    img = np.full((h, w, 3), 255, np.uint8)
    xs_all = np.concatenate([np.asarray(x, float) for x, _ in series.values()])
    ys_all = np.concatenate([np.asarray(y, float) for _, y in series.values()])
    ys_all = ys_all[np.isfinite(ys_all)]
    fx = np.log10 if log_x else (lambda v: np.asarray(v, float))
    x0, x1 = float(fx(xs_all.min())), float(fx(xs_all.max()))
    x1 = x1 if x1 > x0 else x0 + 1
    y1 = float(ys_all.max()) * 1.1 if ys_all.size and ys_all.max() > 0 else 1.0

    def px(x: float, y: float) -> tuple[int, int]:
        u = left + (float(fx(x)) - x0) / (x1 - x0) * (w - left - right)
        v = h - bottom - y / y1 * (h - top - bottom)
        return int(round(u)), int(round(v))

    black, grey, font = (0, 0, 0), (220, 220, 220), cv2.FONT_HERSHEY_SIMPLEX
    for i in range(6):
        yv = y1 * i / 5
        _, v = px(xs_all.min(), yv)
        cv2.line(img, (left, v), (w - right, v), grey, 1)
        cv2.putText(img, f"{yv:.3g}", (5, v + 4), font, 0.4, black, 1, cv2.LINE_AA)
    for xv in sorted(set(xs_all.tolist())):
        u, _ = px(xv, 0)
        cv2.line(img, (u, h - bottom), (u, h - bottom + 5), black, 1)
        cv2.putText(img, f"{xv:g}", (u - 12, h - bottom + 20), font, 0.4, black, 1, cv2.LINE_AA)
    cv2.rectangle(img, (left, top), (w - right, h - bottom), black, 1)
    for i, (label, (xs, ys)) in enumerate(series.items()):
        colour = _COLOURS[i % len(_COLOURS)]
        pts = [px(x, y) for x, y in zip(xs, ys) if np.isfinite(y)]
        for a, b in zip(pts[:-1], pts[1:]):
            cv2.line(img, a, b, colour, 2, cv2.LINE_AA)
        for p in pts:
            cv2.circle(img, p, 4, colour, -1, cv2.LINE_AA)
        cv2.line(img, (left + 10, top + 14 + 18 * i), (left + 34, top + 14 + 18 * i), colour, 2)
        cv2.putText(img, label, (left + 40, top + 18 + 18 * i), font, 0.45, black, 1, cv2.LINE_AA)
    cv2.putText(img, title, (left, 16), font, 0.55, black, 1, cv2.LINE_AA)
    cv2.putText(img, xlabel, (w // 2 - 60, h - 12), font, 0.45, black, 1, cv2.LINE_AA)
    cv2.putText(img, ylabel, (5, top - 4), font, 0.45, black, 1, cv2.LINE_AA)
    return img
