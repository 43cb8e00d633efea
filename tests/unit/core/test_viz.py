"""Curve plots (matplotlib on an Agg canvas): round ticks, a legend, a grid, log-x and percent axes, no pyplot."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from semavoid.eval.core.registry import Benchmark, BenchmarkResult
from semavoid.eval.core.report import write_curves
from semavoid.viz import curve_figure, line_plot, write_line_plot

KS = [16, 32, 64, 128, 256]
# the old OpenCV plot labelled these y values 4.79 / 9.58 / 14.4 / 19.2 / 23.9 (max * 1.1 split in fifths)
SERIES = {"teacher": (KS, [0.2177, 0.2, 0.18, 0.17, 0.16]), "student": (KS, [0.05, 0.03, 0.02, 0.018, None])}


def _labelled_ticks(fig, axis: str, minor: bool = False) -> list[tuple[float, str]]:
    """(value, label) of the ticks inside the view limits of ``fig.axes[0]`` that carry a label, after a draw."""
    fig.canvas.draw()
    ax = fig.axes[0]
    lo, hi = sorted(ax.get_xlim() if axis == "x" else ax.get_ylim())
    which = ax.xaxis if axis == "x" else ax.yaxis
    ticks = zip(which.get_ticklocs(minor=minor), which.get_ticklabels(minor=minor))
    return [(float(v), t.get_text()) for v, t in ticks if lo - 1e-9 <= v <= hi + 1e-9 and t.get_text()]


def _is_round_step(step: float) -> bool:
    mantissa = step / 10 ** math.floor(math.log10(step))
    return any(math.isclose(mantissa, m, rel_tol=1e-6) for m in (1, 2, 2.5, 5, 10))


def test_curve_has_round_y_ticks_in_percent_a_legend_and_a_grid():
    fig = curve_figure(SERIES, title="avoidance", xlabel="k", ylabel="on mask", percent_y=True)
    ys = _labelled_ticks(fig, "y")
    values = np.array([v for v, _ in ys])
    steps = np.diff(values)
    assert len(values) >= 4 and np.allclose(steps, steps[0]) and _is_round_step(steps[0]), values
    assert np.allclose(values / steps[0], np.round(values / steps[0]))  # on the step's grid, from 0
    assert values[0] == 0 and fig.axes[0].get_ylim()[0] == 0  # fractions start at 0
    assert [t for _, t in ys] == [f"{100 * v:.6g}%" for v in values]  # "5%", "10%", ... not 0.05 or "5.0%"
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["teacher", "student"]
    assert all(g.get_visible() for g in ax.get_ygridlines())
    assert (ax.get_title(), ax.get_xlabel(), ax.get_ylabel()) == ("avoidance", "k", "on mask")


def test_log_x_labels_are_the_budgets_themselves():
    pow2 = curve_figure(SERIES)  # log_x by default; powers of two: base 2, one labelled tick per budget
    assert pow2.axes[0].get_xscale() == "log"
    assert [t for _, t in _labelled_ticks(pow2, "x")] == ["16", "32", "64", "128", "256"]
    assert not _labelled_ticks(pow2, "x", minor=True)
    ks = [1000, 2000, 5000, 10000, 20000]  # base 10 over 1.3 decades: 2x and 5x minor ticks labelled too
    dec = curve_figure({"a": (ks, [0.1, 0.2, 0.3, 0.4, 0.5])})
    labels = {t for _, t in _labelled_ticks(dec, "x") + _labelled_ticks(dec, "x", minor=True)}
    assert labels == {"1000", "2000", "5000", "10000", "20000"}
    lin = curve_figure({"a": (list(range(1, 11)), [0.1 * i for i in range(1, 11)])}, log_x=False)
    assert lin.axes[0].get_xscale() == "linear"
    with pytest.raises(ValueError, match="positive"):
        curve_figure({"a": ([0, 1], [0.1, 0.2])})


def test_line_plot_is_an_rgb_array_of_the_size_and_leaves_pyplot_alone():
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    img = line_plot(SERIES, title="t", size=(333, 207))
    assert img.shape == (207, 333, 3) and img.dtype == np.uint8 and img.flags["C_CONTIGUOUS"]
    assert img.min() < 64 and img.max() == 255  # ink on a white page
    assert plt.get_fignums() == before  # no figure registered with pyplot (none to leak or to show)


def test_write_curves_writes_one_png_per_curve_with_gaps(tmp_path):
    bench = Benchmark("hpatches", object, lambda *a: None, x_label="threshold (px)")
    results = {
        "sift": BenchmarkResult({}, curves={"mma": ([1, 2, 3], [0.5, None, 0.9]), "count": ([1, 2, 3], [3, 9, 27])}),
        "student": BenchmarkResult({}, curves={"mma": ([1, 2, 3], [0.4, 0.7, float("nan")])}),
    }
    paths = write_curves(tmp_path, bench, results)
    assert [p.name for p in paths] == ["mma.png", "count.png"]
    for p in paths:
        assert cv2.imread(str(p)).shape == (420, 640, 3)
    direct = write_line_plot(tmp_path / "direct.png", SERIES, size=(300, 200))
    assert cv2.imread(str(direct)).shape == (200, 300, 3)
