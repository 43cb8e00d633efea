"""Pictures: keypoint overlays with tinted masks (OpenCV), and curve plots (matplotlib, Agg, no pyplot)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
from torch import Tensor

if TYPE_CHECKING:  # matplotlib is imported lazily, inside the plotting functions
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["draw_keypoints", "overlay_grid", "line_plot", "curve_figure", "write_line_plot"]

Series = Mapping[str, tuple[Sequence[float], Sequence[float]]]
"""``{label: (xs, ys)}``: one line per label; a ``None`` or non-finite y leaves a gap."""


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
    """Stack RGB tiles in rows with optional column titles above; every cell is as large as the largest tile, and
    a smaller tile sits in its cell's top-left corner on white."""
    tiles = [t for r in rows for t in r]
    tile_h, tile_w = max(t.shape[0] for t in tiles), max(t.shape[1] for t in tiles)
    n_cols = max(len(r) for r in rows)
    head = 22 if titles else 0
    out = np.full((head + len(rows) * (tile_h + pad) + pad, n_cols * (tile_w + pad) + pad, 3), 255, np.uint8)
    for j, t in enumerate(titles):
        cv2.putText(out, t, (pad + j * (tile_w + pad), 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    for i, row in enumerate(rows):
        for j, tile in enumerate(row):
            y, x = head + pad + i * (tile_h + pad), pad + j * (tile_w + pad)
            out[y : y + tile.shape[0], x : x + tile.shape[1]] = tile
    return out


_MARKERS = "os^Dv<>p"  # one per series, so that overlapping lines stay told apart


def _finite(values: Sequence[float]) -> np.ndarray:
    a = np.asarray([np.nan if v is None else v for v in values], float)
    return np.where(np.isfinite(a), a, np.nan)


def _log_x_axis(ax: Axes, xs: np.ndarray) -> None:
    """Log x axis with plain-number labels: base 2 when every x is a power of two (budgets 16, 32, ...), else base
    10 with the 2x and 5x minor ticks labelled too when the data span two decades or less (1000, 2000, 5000, ...)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    if xs.size and (xs <= 0).any():
        raise ValueError(f"log_x needs positive x values, got min {xs.min():g}")
    plain = FuncFormatter(lambda v, _: f"{v:g}")
    powers_of_two = xs.size > 0 and bool(np.all(np.log2(xs) == np.round(np.log2(xs))))
    base = 2 if powers_of_two else 10
    ax.set_xscale("log", base=base)
    ax.xaxis.set_major_locator(LogLocator(base=base))
    ax.xaxis.set_major_formatter(plain)
    span = math.log10(xs.max() / xs.min()) if xs.size else math.inf
    if base == 2 or span > 2:
        ax.xaxis.set_minor_formatter(NullFormatter())
        return

    def minor(v: float, _: int) -> str:
        mantissa = v / 10 ** math.floor(math.log10(v) + 1e-9)
        return f"{v:g}" if round(mantissa) in (2, 5) else ""

    ax.xaxis.set_minor_formatter(FuncFormatter(minor))


def curve_figure(
    series: Series,
    *,
    title: str = "",
    xlabel: str = "",
    ylabel: str = "",
    size: tuple[int, int] = (640, 420),
    log_x: bool = True,
    percent_y: bool = False,
    dpi: int = 100,
) -> Figure:
    """A matplotlib ``Figure`` (Agg canvas attached, pyplot untouched) with one line and markers per series.

    Args:
        series: ``{label: (xs, ys)}``, each a sequence of N floats; the labels make the legend.
        size: ``(width, height)`` of the picture in pixels at ``dpi``.
        log_x: log x axis (needs x > 0); base 2 when every x is a power of two.
        percent_y: the ys are fractions, labelled as percentages (0.25 -> 25%).

    Returns:
        the figure; its single ``Axes`` is ``fig.axes[0]``, with round y ticks (matplotlib's default locator),
        starting at 0 when no y is negative, a grid, axis labels, a title and a legend.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter

    fig = Figure(figsize=((size[0] + 0.5) / dpi, (size[1] + 0.5) / dpi), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    data = {label: (_finite(xs), _finite(ys)) for label, (xs, ys) in series.items()}
    for i, (label, (xs, ys)) in enumerate(data.items()):  # unclipped: a series at 0 sits on the axis, not under it
        ax.plot(xs, ys, marker=_MARKERS[i % len(_MARKERS)], markersize=5, linewidth=1.8, label=label, clip_on=False)
    xs_all = np.concatenate([xs for xs, _ in data.values()] or [np.zeros(0)])
    ys_all = np.concatenate([ys for _, ys in data.values()] or [np.zeros(0)])
    xs_all, ys_all = xs_all[np.isfinite(xs_all)], ys_all[np.isfinite(ys_all)]
    if log_x:
        _log_x_axis(ax, xs_all)
    if not (ys_all < 0).any():
        ax.set_ylim(bottom=0)
    if percent_y:
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{100 * v:.6g}%"))  # 0.25 -> 25%
    ax.grid(True, which="major", alpha=0.35)
    ax.grid(True, which="minor", axis="x", alpha=0.15)
    ax.set(title=title, xlabel=xlabel, ylabel=ylabel)
    if data:
        ax.legend(loc="best", frameon=True)
    return fig


def line_plot(
    series: Series,
    *,
    title: str = "",
    xlabel: str = "",
    ylabel: str = "",
    size: tuple[int, int] = (640, 420),
    log_x: bool = True,
    percent_y: bool = False,
) -> np.ndarray:
    """RGB uint8 picture ``(H, W, 3)``, ``(W, H) = size``, of :func:`curve_figure` (same arguments)."""
    fig = curve_figure(series, title=title, xlabel=xlabel, ylabel=ylabel, size=size, log_x=log_x, percent_y=percent_y)
    fig.canvas.draw()
    return np.ascontiguousarray(np.asarray(fig.canvas.buffer_rgba())[..., :3])


def write_line_plot(
    path: str | Path,
    series: Series,
    *,
    title: str = "",
    xlabel: str = "",
    ylabel: str = "",
    size: tuple[int, int] = (640, 420),
    log_x: bool = True,
    percent_y: bool = False,
) -> Path:
    """Write :func:`curve_figure` (same arguments) as a PNG of ``size`` pixels to ``path``; returns the path."""
    fig = curve_figure(series, title=title, xlabel=xlabel, ylabel=ylabel, size=size, log_x=log_x, percent_y=percent_y)
    path = Path(path)
    fig.savefig(path, format="png")
    return path
