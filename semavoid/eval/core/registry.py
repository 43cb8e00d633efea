"""Benchmarks by name. Each is a function ``run(cache, conf, out_dir) -> BenchmarkResult`` with a dataclass schema
for its config (unknown keys fail at start-up, before any extraction)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ...config import parse_section
from ...registry import Registry

__all__ = [
    "BenchmarkResult", "Benchmark", "BENCHMARKS", "register_benchmark", "get_benchmark", "benchmark_config",
    "load_plugins", "validated_config",
]  # fmt: skip


@dataclass
class BenchmarkResult:
    """What a benchmark run produces.

    Attributes:
        metrics: flat ``{key: value}`` written to ``results.json`` (e.g. ``mma@3``, ``on_mask@1000``).
        rows: one dict per evaluated item (image, pair), written to ``items.csv``.
        curves: named ``(x, y)`` series for plots, e.g. ``{"on_mask": ([1000, 2000], [0.2, 0.25])}``.
        info: counts and settings worth reporting (images kept, items skipped and why).
        figures: named lists of ``(H,W,3)`` uint8 tiles, one per shown item (``"original"`` plus one list per
            output kind); written as grids, one column per method.
    """

    metrics: dict[str, float]
    rows: list[dict[str, Any]] = field(default_factory=list)
    curves: dict[str, tuple[list[float], list[float]]] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    figures: dict[str, list[Any]] = field(default_factory=dict)


@dataclass
class Benchmark:
    name: str
    schema: type
    run: Callable[..., BenchmarkResult]
    x_label: str = ""
    lower_is_better: tuple[str, ...] = ()
    table_keys: tuple[str, ...] = ()
    log_x: bool = False
    matches: bool = False


ENTRY_POINT_GROUP = "semavoid.benchmarks"
# imported on the registry's first read, not with semavoid.eval: training imports the package, never a benchmark
BUILTIN_BENCHMARKS = tuple(f"semavoid.eval.{name}.benchmark" for name in ("avoidance", "hpatches", "relpose"))
BENCHMARKS: Registry[Benchmark] = Registry(
    "benchmark", group=ENTRY_POINT_GROUP, origin=lambda bench: bench.run, builtins=BUILTIN_BENCHMARKS
)


def register_benchmark(
    name: str,
    schema: type,
    *,
    x_label: str = "",
    lower_is_better: tuple[str, ...] = (),
    table_keys: tuple[str, ...] = (),
    log_x: bool = False,
    matches: bool = False,
) -> Callable[[Callable[..., BenchmarkResult]], Callable[..., BenchmarkResult]]:
    """Decorator registering ``run(cache, conf, out_dir) -> BenchmarkResult`` under ``name``.

    Args:
        x_label: x axis of the curves.
        lower_is_better: metric-key prefixes where smaller wins (for the bold in comparison tables).
        table_keys: metric-key prefixes shown in comparison tables (overall values; per-subset keys hold a ``/``).
        log_x: plot the curves on a log x axis.
        matches: the benchmark matches features: ``run`` also takes ``matcher=`` (a
            :class:`~semavoid.eval.matching.matchers.Matcher`, what ``matcher=mnn|lightglue`` builds).
    """

    def deco(fn: Callable[..., BenchmarkResult]) -> Callable[..., BenchmarkResult]:
        BENCHMARKS.add(
            name, Benchmark(name, schema, fn, x_label, tuple(lower_is_better), tuple(table_keys), log_x, matches)
        )
        return fn

    return deco


def load_plugins() -> list[str]:
    """Import every module named in the ``semavoid.benchmarks`` entry-point group (each registers its benchmarks,
    e.g. ``privacy = "semavoid.privacy.benchmark"``); once per process. Returns the loaded entry-point names."""
    return BENCHMARKS.load_plugins()


def get_benchmark(name: str) -> Benchmark:
    """The registered benchmark ``name`` (the plug-ins loaded first if it is not; the registered names otherwise)."""
    return BENCHMARKS.lookup(name)


def validated_config(schema: type, conf: Mapping[str, Any], what: str) -> Any:
    """``conf`` (less its ``name`` key) as an instance of the dataclass ``schema``
    (:func:`~semavoid.config.parse_section`: a typo fails naming ``what``, e.g. ``"benchmark hpatches"``, the key
    and the valid keys)."""
    return parse_section(schema, {k: v for k, v in conf.items() if k != "name"}, what)


def benchmark_config(bench: Benchmark, conf: Mapping[str, Any]) -> Any:
    """``conf`` validated against the benchmark's schema (a typo fails naming the key and the valid ones)."""
    return validated_config(bench.schema, conf, f"benchmark {bench.name}")


def result_paths(out_dir: Path) -> dict[str, Path]:
    """Where a run's outputs go."""
    return {"results": out_dir / "results.json", "items": out_dir / "items.csv", "features": out_dir / "features.h5"}
