"""Writing benchmark outputs: ``results.json`` (flat), ``items.csv``, curve plots and Markdown comparison tables."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2

from ...utils import json_number
from ...viz import overlay_grid, write_line_plot
from .registry import Benchmark, BenchmarkResult

__all__ = ["write_result", "write_curves", "write_figures", "comparison_table", "table_columns"]

_PERCENT = ("on_mask@", "mma@", "mha@", "maa@", "acc@", "keypoints_in_mask@", "ink_in_mask@", "pose@", "localization@")


def write_result(out_dir: Path, bench: Benchmark, method: str, result: BenchmarkResult) -> dict[str, Any]:
    """Write ``results.json`` (``benchmark``, ``method``, ``matcher`` where one matched, and the metric keys, flat),
    ``items.csv`` and the curves.

    Returns:
        the JSON object written.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    flat: dict[str, Any] = {"benchmark": bench.name, "method": method}
    if "matcher" in result.info:  # the matching benchmarks: which matcher made the matches (mnn, lightglue:disk)
        flat["matcher"] = str(result.info["matcher"])
    flat |= {k: json_number(v) for k, v in result.metrics.items()}
    (out_dir / "results.json").write_text(json.dumps(flat, indent=2) + "\n")
    (out_dir / "info.json").write_text(json.dumps(result.info, indent=2, default=str) + "\n")
    if result.rows:
        keys = list(dict.fromkeys(k for r in result.rows for k in r))
        with open(out_dir / "items.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=keys)
            w.writeheader()
            w.writerows({k: json_number(v) for k, v in r.items()} for r in result.rows)
    write_curves(out_dir, bench, {method: result})
    write_figures(out_dir, {method: result})
    return flat


def _is_fraction(curve: str) -> bool:
    """Whether a curve's ys are fractions (``on_mask``, ``mma``, ``accuracy``...), plotted as percentages."""
    return f"{curve}@" in _PERCENT or curve == "accuracy"


def write_figures(out_dir: Path, results: Mapping[str, BenchmarkResult]) -> list[Path]:
    """``grid_<kind>.png`` per figure kind: rows are items, columns the original then each method's tile."""
    kinds = list(dict.fromkeys(k for r in results.values() for k in r.figures if k != "original"))
    originals = next((r.figures["original"] for r in results.values() if "original" in r.figures), [])
    paths = []
    for kind in kinds:
        cols = {m: r.figures[kind] for m, r in results.items() if kind in r.figures}
        rows = [[originals[i]] + [tiles[i] for tiles in cols.values()] for i in range(len(originals))]
        if not rows:
            continue
        grid = overlay_grid(rows, titles=["original", *cols])
        path = out_dir / f"grid_{kind}.png"
        cv2.imwrite(str(path), cv2.cvtColor(grid, cv2.COLOR_RGB2BGR))
        paths.append(path)
    return paths


def write_curves(out_dir: Path, bench: Benchmark, results: Mapping[str, BenchmarkResult]) -> list[Path]:
    """One PNG per curve name (``<curve>.png``) with a line per method (y in % where the curve is a fraction)."""
    names = list(dict.fromkeys(c for r in results.values() for c in r.curves))
    paths = []
    for name in names:
        series = {m: r.curves[name] for m, r in results.items() if name in r.curves}
        series = {m: (x, [float("nan") if y is None else y for y in ys]) for m, (x, ys) in series.items()}
        path = write_line_plot(
            out_dir / f"{name}.png",
            series,
            title=f"{bench.name}: {name}",
            xlabel=bench.x_label,
            ylabel=name,
            log_x=bench.log_x,
            percent_y=_is_fraction(name),
        )
        paths.append(path)
    return paths


def table_columns(bench: Benchmark, metrics: Sequence[Mapping[str, Any]]) -> list[str]:
    """The overall metric keys (no per-subset ``/``) matching the benchmark's table prefixes, in order."""
    keys = list(dict.fromkeys(k for m in metrics for k in m))
    return [k for p in bench.table_keys for k in keys if k.startswith(p) and "/" not in k]


def _fmt(key: str, v: Any) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    if isinstance(v, str):
        return v
    return f"{100 * v:.2f}" if key.startswith(_PERCENT) else f"{v:.2f}"


def comparison_table(bench: Benchmark, metrics: Mapping[str, Mapping[str, Any]]) -> str:
    """A Markdown table, one row per method, best value of each column in bold (percentages for fractions)."""
    cols = table_columns(bench, list(metrics.values()))
    lines = ["| method | " + " | ".join(cols) + " |", "|---|" + "---:|" * len(cols)]
    best: dict[str, float] = {}
    for c in cols:
        vals = [float(m[c]) for m in metrics.values() if isinstance(m.get(c), int | float) and math.isfinite(m[c])]
        if vals:
            best[c] = min(vals) if c.startswith(bench.lower_is_better) else max(vals)
    for method, m in metrics.items():
        cells = []
        for c in cols:
            text = _fmt(c, m.get(c))
            v = m.get(c)
            is_best = c in best and isinstance(v, int | float) and math.isclose(float(v), best[c], rel_tol=1e-9)
            cells.append(f"**{text}**" if is_best and len(metrics) > 1 else text)
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    unit = "fractions in %" if any(c.startswith(_PERCENT) for c in cols) else ""
    return "\n".join(lines) + (f"\n\n({unit}; best in bold)" if unit else "") + "\n"
