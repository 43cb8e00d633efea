"""One evaluation run from a composed config: a benchmark for one feature method, or several compared in one
table (what ``semavoid-eval`` runs)."""

from __future__ import annotations

import json
import logging
from importlib import resources
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from ..errors import ConfigError
from ..eval.core.cache import FeatureCache
from ..eval.core.registry import Benchmark, BenchmarkResult, benchmark_config, get_benchmark
from ..eval.core.report import comparison_table, write_curves, write_figures, write_result
from ..eval.matching.matchers import build_matcher
from ..features import GroundTruthMasker, PlainExtractor, SemanticFilter, build_features
from ..features.semantic_filter import ORACLE_TAG
from ..masks.base import build_mask_source
from ..utils import ensure_writable

log = logging.getLogger("semavoid.eval")

__all__ = ["evaluate"]

TOP_LEVEL = {
    "benchmark", "features", "compare", "compare_overrides", "sn", "semantic_filter", "cache", "task_name", "paths",
    "matcher",
}  # fmt: skip
SN_SUFFIX = "+SN"


SEMANTIC_FILTER_KEYS = ("masks", "dilate", "mode")
PAPER_SN_MODEL = (
    "set semantic_filter.masks.model=<YOLOv8-seg weights>, e.g. yolov8x-seg.pt (ultralytics downloads it on a "
    "connected machine) or the path of a local copy"
)


def _is_oracle(spec: DictConfig) -> bool:
    """Whether ``semantic_filter`` takes the benchmark's own masks (``masks: gt``), an oracle segmentation network."""
    return isinstance(spec.get("masks", "gt"), str) and spec.get("masks", "gt") == "gt"


def _check_masks(spec: DictConfig) -> None:
    """Refuse a ``semantic_filter`` that cannot be built (unknown options, unset weights) before anything runs."""
    unknown = sorted(set(spec) - set(SEMANTIC_FILTER_KEYS))
    if unknown:
        raise ConfigError(f"unknown semantic_filter option(s) {unknown}; valid: {list(SEMANTIC_FILTER_KEYS)}")
    masks, dilate = spec.get("masks", "gt"), int(spec.get("dilate", 0))
    if _is_oracle(spec):
        return
    if not (isinstance(masks, DictConfig) and ("_target_" in masks or "name" in masks)):
        raise ConfigError(
            f"semantic_filter.masks must be 'gt' or a mask-source config (name or _target_), got {masks!r}"
        )
    if dilate:
        raise ConfigError(
            "semantic_filter.dilate applies to masks 'gt'; set the dilate of the mask source instead "
            f"(semantic_filter.masks.dilate={dilate})"
        )
    missing = sorted(k.rsplit(".", 1)[-1] for k in OmegaConf.missing_keys(masks))  # full paths in a run
    if missing:
        hint = f"; {PAPER_SN_MODEL}" if "model" in missing else ""
        raise ConfigError(f"semantic_filter.masks needs {missing}{hint}")


def _masker(spec: DictConfig) -> Any:
    """The masker of ``semantic_filter``: ``masks: gt`` (the benchmark's masks, an oracle) or a mask-source config."""
    _check_masks(spec)
    if _is_oracle(spec):
        return GroundTruthMasker(dilate=int(spec.get("dilate", 0)))
    # any mask source: YOLOv8-seg run on each image, a folder of masks...
    return build_mask_source(OmegaConf.to_container(spec.masks, resolve=True))


def _extractor(features: DictConfig, sn: bool, cfg: DictConfig) -> Any:
    spec = OmegaConf.to_container(features, resolve=True)
    method = build_features(spec)
    if not sn:
        return PlainExtractor(method)
    return SemanticFilter(method, _masker(cfg.semantic_filter), mode=str(cfg.semantic_filter.get("mode", "filter")))


def _matcher(bench: Benchmark, cfg: DictConfig, features: DictConfig, extractor: Any) -> Any:
    """The matcher of ``cfg.matcher`` for one compared method (None for a benchmark that matches nothing)."""
    conf = OmegaConf.to_container(cfg.matcher, resolve=True) if cfg.get("matcher") is not None else None
    if not bench.matches:
        if conf and conf.get("name") != "mnn":
            raise ConfigError(f"benchmark {bench.name} matches no features: matcher={conf.get('name')} does not apply")
        return None
    return build_matcher(conf, extractor.method, OmegaConf.to_container(features, resolve=True))


def _features_conf(name: str, cfg: DictConfig) -> DictConfig:
    """``conf/features/<name>.yaml`` (or a yaml file path), resolved against the evaluation's composed config."""
    path = Path(name)
    if not (path.suffix in (".yaml", ".yml") and path.is_file()):
        res = resources.files("semavoid.conf").joinpath("features", f"{name}.yaml")
        if not res.is_file():
            known = sorted(
                p.name[:-5]
                for p in resources.files("semavoid.conf").joinpath("features").iterdir()
                if p.name.endswith(".yaml")
            )
            raise ConfigError(f"unknown feature method {name!r} in compare; valid: {known} (or a .yaml path)")
        path = Path(str(res))
    run = cfg.copy()
    OmegaConf.set_struct(run, False)
    # replaced, not merged: interpolations resolve against the composed config; then the overrides shared by all methods
    run.features = OmegaConf.merge(OmegaConf.load(path), cfg.get("compare_overrides") or {})
    return run.features


def _label(features: DictConfig, fallback: str, sn: bool, cfg: DictConfig) -> str:
    """The method's label; a ``+SN`` row on the benchmark's own masks says so (``NAME+SN(oracle)``) in every table,
    folder and results file, so it is never read as the paper's segmentation-network baseline."""
    base = str(features.get("label") or fallback)
    if not sn:
        return base
    return base + SN_SUFFIX + (ORACLE_TAG if _is_oracle(cfg.semantic_filter) else "")


def _run_one(
    bench: Benchmark, conf: Any, extractor: Any, out_dir: Path, cache_mode: str, matcher: Any = None
) -> BenchmarkResult:
    ensure_writable(out_dir)
    with FeatureCache(out_dir / "features.h5", extractor, mode=cache_mode) as cache:
        result = bench.run(cache, conf, out_dir, **({} if matcher is None else {"matcher": matcher}))
    result.info["features"] = extractor.identity()
    return result


def _matcher_note(results: dict[str, BenchmarkResult]) -> str:
    """The table's last line: which matcher made the matches of each method (nothing for other benchmarks)."""
    used = {label: r.info["matcher"] for label, r in results.items() if "matcher" in r.info}
    if not used:
        return ""
    if len(set(used.values())) == 1:
        return f"\nmatcher: {next(iter(used.values()))}\n"
    return "\nmatcher: " + ", ".join(f"{label} {m}" for label, m in used.items()) + "\n"


def _check_compare_overrides() -> None:
    """``features...`` overrides would silently not apply to the compared methods: refuse them."""
    try:
        from hydra.core.hydra_config import HydraConfig

        task = list(HydraConfig.get().overrides.task)
    except ValueError:  # composed outside a Hydra run (tests, notebooks): nothing was overridden on a command line
        return
    bad = [o for o in task if o.lstrip("+~").split("=")[0].split(".")[0] == "features"]
    if bad:
        raise ConfigError(
            f"compare ignores {bad}: every compared method uses its own conf/features file. Change all of them with "
            "compare_overrides (e.g. 'compare_overrides={descriptor: {name: patch}}'), the budget with "
            "benchmark.max_keypoints=N, or list the path of an edited features .yaml in compare"
        )


def evaluate(cfg: DictConfig) -> dict[str, Any]:
    """Run the configured benchmark; return ``{method label: results.json content}``."""
    if "benchmark" not in cfg or cfg.benchmark is None:
        raise ConfigError("choose a benchmark: +benchmark=avoidance, hpatches, relpose or privacy")
    unknown = sorted(set(cfg) - TOP_LEVEL)
    if unknown:
        raise ConfigError(f"unknown top-level key(s) {unknown}; valid: {sorted(TOP_LEVEL)}")
    bench = get_benchmark(str(cfg.benchmark.get("name")))
    conf = benchmark_config(bench, OmegaConf.to_container(cfg.benchmark, resolve=True))
    out_dir = Path(cfg.paths.output_dir)
    cache_mode = str(cfg.get("cache", "reuse"))
    if not cfg.compare:
        label = _label(cfg.features, "features", bool(cfg.sn), cfg)
        extractor = _extractor(cfg.features, bool(cfg.sn), cfg)
        matcher = _matcher(bench, cfg, cfg.features, extractor)
        result = _run_one(bench, conf, extractor, out_dir, cache_mode, matcher)
        flat = write_result(out_dir, bench, label, result)
        print(comparison_table(bench, {label: flat}) + _matcher_note({label: result}))
        print(f"wrote {out_dir / 'results.json'}, items.csv and {', '.join(f'{c}.png' for c in result.curves)}")
        return {label: flat}
    _check_compare_overrides()
    return _compare(cfg, bench, conf, out_dir, cache_mode)


def _compare(cfg: DictConfig, bench: Benchmark, conf: Any, out_dir: Path, cache_mode: str) -> dict[str, Any]:
    """Every method of ``cfg.compare`` in its own folder, then the shared curves, figures and table."""
    results: dict[str, BenchmarkResult] = {}
    flats: dict[str, Any] = {}
    if any(str(entry).endswith(SN_SUFFIX) for entry in cfg.compare):
        _check_masks(cfg.semantic_filter)  # an unset YOLOv8-seg path fails now, not after the other methods ran
    for entry in cfg.compare:
        name, sn = (entry[: -len(SN_SUFFIX)], True) if str(entry).endswith(SN_SUFFIX) else (str(entry), False)
        feats = _features_conf(name, cfg)
        label = _label(feats, Path(name).stem, sn, cfg)
        if label in results:
            raise ConfigError(f"two compared methods are both labelled {label!r}; give one a features label")
        sub = out_dir / label.replace("/", "_")
        log.info("evaluating %s", label)
        extractor = _extractor(feats, sn, cfg)
        matcher = _matcher(bench, cfg, feats, extractor)
        results[label] = _run_one(bench, conf, extractor, sub, cache_mode, matcher)
        flats[label] = write_result(sub, bench, label, results[label])
    write_curves(out_dir, bench, results)
    write_figures(out_dir, results)
    table = comparison_table(bench, flats) + _matcher_note(results)
    (out_dir / "comparison.md").write_text(table)
    (out_dir / "comparison.json").write_text(json.dumps(flats, indent=2) + "\n")
    print(table)
    print(f"wrote {out_dir / 'comparison.md'}, comparison.json and one folder per method")
    return flats
