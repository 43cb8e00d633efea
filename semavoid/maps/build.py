"""A COLMAP map from a folder of images, stage by stage: features -> matches -> database -> verification -> mapping.

Each stage writes a file of the output folder (``features.h5``, ``matches.h5``, ``pairs.txt``, ``database.db``,
``sparse/0``), so an interrupted run resumes from the features and matches it already has; ``summary.json`` marks a
finished map.
"""

from __future__ import annotations

import json
import logging
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, DataError
from ..eval.core.cache import FeatureCache
from ..eval.matching.matchers import Matcher
from ..features import Extractor, Features
from ..features.h5 import identity_json
from ..utils import json_number
from . import colmap
from .localize import DEFAULT_THRESHOLDS, localize_queries
from .matches import OVERWRITE_HINT
from .options import MapInputs, MapOptions
from .pairs import make_pairs, write_pairs
from .plot import reprojection_overlays, top_view
from .stages import Size, extract_all, match_all
from .stats import class_statistics, map_statistics, observed_on_class, pose_errors, pose_key

log = logging.getLogger("semavoid.maps")

__all__ = ["MapOptions", "MapInputs", "PreparedMap", "prepare_map", "reconstruct", "write_summary", "build_map"]


def _unregistered(rec: Any, names: list[str], raw: Mapping, verified: Mapping) -> dict[str, dict[str, int]]:
    """Each image the map left out, with its raw matches and verified inliers summed over its pairs."""
    reg = set() if rec is None else {im.name for im in rec.images.values() if im.has_pose}
    out = {}
    for n in names:
        if n not in reg:
            out[n] = {"matches": int(sum(len(m) for p, m in raw.items() if n in p)),
                      "verified_inliers": int(sum(v for p, v in verified.items() if n in p))}  # fmt: skip
    return out


def _jsonable(obj: Any) -> Any:
    """``obj`` with every number as JSON holds it (NaN -> null) and numpy scalars as Python ones."""
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.integer):
        return int(obj)
    return json_number(obj)


@dataclass
class PreparedMap:
    """Everything a reconstruction starts from: features, matches and the verified COLMAP database.

    Attributes:
        names: the mapped images that could be read.
        features: name -> features of every readable mapped image and query.
        sizes: name -> ``(W, H)``.
        pairs: the matched pairs; raw: their matches ``(M,2)``; verified: their verified inlier counts.
        skipped: unreadable images.
        database: the COLMAP database (verified).
        identity: the feature method's and the matcher's identities.
        matcher: what matched the pairs (and localises the queries).
    """

    inputs: MapInputs
    names: list[str]
    features: dict[str, Features]
    sizes: dict[str, Size]
    pairs: list[tuple[str, str]]
    raw: dict[tuple[str, str], np.ndarray]
    verified: dict[tuple[str, str], int]
    skipped: list[str]
    database: Path
    identity: dict[str, Any]
    matcher: Matcher


def _sizes_seen(sizes: Mapping[str, tuple[int, int]], names: Sequence[str]) -> dict[tuple[int, int], str]:
    """The sizes among ``names``, each with the first image of that size."""
    by_size: dict[tuple[int, int], str] = {}
    for name in names:
        by_size.setdefault(sizes[name], name)
    return by_size


def _check_one_camera(
    sizes: Mapping[str, tuple[int, int]], names: Sequence[str], intrinsics: Sequence[float] | None, mode: str
) -> None:
    """Refuse one camera for images of several sizes: COLMAP would skip the others (``camera_mode=single``, or
    ``per_folder`` within a folder) or map them, and localise the queries, with the wrong intrinsics
    (``intrinsics.txt``). ``names``: the mapped images; ``sizes`` also holds the queries'."""

    def listed(by_size: Mapping[tuple[int, int], str]) -> str:
        return ", ".join(f"{n}: {w}x{h}" for (w, h), n in list(by_size.items())[:3])

    if intrinsics is not None and len(every := _sizes_seen(sizes, list(sizes))) > 1:
        raise DataError(f"intrinsics.txt gives one camera, but the images come in {len(every)} sizes "
                        f"({listed(every)}): remove it to let COLMAP estimate the cameras, or map each size on its "
                        "own")  # fmt: skip
    groups = {"": list(names)} if mode == "single" else {}
    if mode == "per_folder":
        for name in names:
            groups.setdefault(str(Path(name).parent), []).append(name)
    for folder, members in groups.items():
        if len(mapped := _sizes_seen(sizes, members)) > 1:
            where = f"every image of {folder}/" if folder and folder != "." else "every image"
            raise ConfigError(f"map.camera_mode={mode} gives {where} one camera, but they come in {len(mapped)} "
                              f"sizes ({listed(mapped)}): use map.camera_mode=auto or per_image")  # fmt: skip


def prepare_map(
    inputs: MapInputs,
    cache: FeatureCache,
    matcher: Matcher,
    out: Path,
    opts: MapOptions,
    *,
    metric: str = "l2",
    hint: str = OVERWRITE_HINT,
) -> PreparedMap:
    """Features (through ``cache``), pairs, matches (``out/matches.h5``) and the verified ``out/database.db``;
    ``hint``: what the refusal of a matches file made with other settings tells the user to do.

    Raises:
        DataError: fewer than two readable images; ``intrinsics.txt`` for images of several sizes.
        ConfigError: ``camera_mode=single`` for images of several sizes.
    """
    feats, sizes, skipped = extract_all(cache, inputs.image_dir, [*inputs.names, *inputs.queries], inputs.masks)
    names = [n for n in inputs.names if n in feats]
    if len(names) < 2:
        raise DataError(f"a map needs at least 2 readable images, {len(names)} of {len(inputs.names)} were")
    _check_one_camera(sizes, names, inputs.intrinsics, opts.camera_mode)
    pairs = make_pairs(names, opts.pairs, opts.window, opts.pairs_file or None)
    write_pairs(out / "pairs.txt", pairs)
    identity = {"features": cache.extractor.identity(), "matcher": matcher.identity()}
    raw = match_all(feats, sizes, pairs, matcher, metric, identity_json(identity | {"pairs": opts.pairs}), out, hint)
    db = out / "database.db"
    colmap.import_database(db, inputs.image_dir, {n: feats[n].keypoints for n in names}, raw,
                           mode=opts.camera_mode, intrinsics=inputs.intrinsics)  # fmt: skip
    colmap.verify_pairs(db, out / "pairs.txt", min_inliers=opts.min_inliers, max_error=opts.ransac_max_error)
    verified = colmap.verified_pairs(db)
    return PreparedMap(inputs, names, feats, sizes, pairs, raw, verified, skipped, db, identity, matcher)


def _failure(prep: PreparedMap, min_inliers: int) -> str:
    best = sorted(prep.verified.items(), key=lambda kv: -kv[1])[:5]
    return (
        f"COLMAP reconstructed nothing: {len(prep.verified)} of {len(prep.pairs)} pairs verified with >= "
        f"{min_inliers} inliers (best: {', '.join(f'{a}-{b}: {n}' for (a, b), n in best) or 'none'})"
    )


def _nothing_localized(inputs: MapInputs, queries: int) -> dict[str, Any]:
    """The localisation figures of a map that reconstructed nothing: no query localised, so a benchmark's medians
    count a failed run as wrong."""
    out: dict[str, Any] = {"queries": queries, "localized": 0.0, "localization": {"per_query": {}, "skipped": []}}
    if any(q in inputs.truth for q in inputs.queries):
        out |= {pose_key("localization", p, r): 0.0 for p, r in inputs.thresholds or DEFAULT_THRESHOLDS}
    return out


# seed offset between the attempts of one mapping, far from the benchmark's runs (seed + r)
_ATTEMPT_SEEDS = 1000


def _best_attempt(prep: PreparedMap, opts: MapOptions, out: Path, seed: int) -> tuple[Any, list[dict[str, int]]]:
    """The largest of ``opts.attempts`` mappings (most registered images, then most points; the first on ties) and
    what each attempt gave."""
    recs, tried = [], []
    for k in range(opts.attempts):
        models = out / "models" if opts.attempts == 1 else out / "models" / f"attempt{k}"
        rec = colmap.run_mapper(prep.database, prep.inputs.image_dir, models, mapper=opts.mapper,
                                seed=seed + _ATTEMPT_SEEDS * k, fixed_intrinsics=prep.inputs.intrinsics is not None,
                                options=opts.mapper_options)  # fmt: skip
        recs.append(rec)
        size = (0, 0) if rec is None else (rec.num_reg_images(), rec.num_points3D())
        tried.append({"seed": seed + _ATTEMPT_SEEDS * k, "registered": size[0], "points3D": size[1]})
    best = max(range(len(recs)), key=lambda k: (tried[k]["registered"], tried[k]["points3D"], -k))
    if opts.attempts > 1:
        log.info("kept attempt %d of %d: %s", best, opts.attempts, tried)
    return recs[best], tried


def reconstruct(prep: PreparedMap, opts: MapOptions, out: Path, seed: int) -> tuple[Any, dict[str, Any]]:
    """One mapping of ``prep`` with COLMAP's ``seed`` (the best of ``opts.attempts``): the model
    (``out/sparse/0``, pictures) and its summary."""
    inputs = prep.inputs
    rec, tried = _best_attempt(prep, opts, out, seed)
    summary: dict[str, Any] = {**prep.identity, "seed": seed, **map_statistics(rec, len(prep.names))}
    if opts.attempts > 1:
        summary["attempts"] = tried
    summary["mapper"] = {"name": opts.mapper, "options": opts.mapper_options or {}}
    summary["skipped"] = prep.skipped
    summary["unregistered"] = _unregistered(rec, prep.names, prep.raw, prep.verified)
    summary["verified_pairs"] = len(prep.verified)
    # pose@ is 0 for a map that posed too few views to align (or none): a failed run counts as wrong
    pos, rot = zip(*inputs.thresholds) if inputs.thresholds else ((), ())
    summary.update(pose_errors(rec, {n: inputs.truth[n] for n in prep.names if n in inputs.truth}, pos, rot))
    if rec is None:  # the class counts and the error medians stay absent
        summary["failure"] = _failure(prep, opts.min_inliers)
        if inputs.queries:
            summary.update(_nothing_localized(inputs, sum(q in prep.features for q in inputs.queries)))
        return None, summary
    (out / "sparse" / "0").mkdir(parents=True, exist_ok=True)
    rec.write(out / "sparse" / "0")
    on_class = {i for i, (n_in, _) in observed_on_class(rec, inputs.masks).items() if n_in}
    top_view(rec, on_class, out / "map.png")
    reprojection_overlays(rec, inputs.image_dir, inputs.masks, out / "reprojections.png")
    if inputs.masks:
        summary.update(class_statistics(rec, inputs.masks))
    if inputs.queries:
        summary.update(_localize(prep, rec))
    return rec, summary


def _localize(prep: PreparedMap, rec: Any) -> dict[str, Any]:
    """The queries localised against ``rec``: flat recall keys for the tables, per-query details nested."""
    inputs = prep.inputs
    queries = {q: prep.features[q] for q in inputs.queries if q in prep.features}
    loc = localize_queries(rec, prep.features, queries, prep.sizes, prep.matcher, inputs.intrinsics,
                           truth=inputs.truth or None, thresholds=inputs.thresholds or DEFAULT_THRESHOLDS)  # fmt: skip
    loc.pop("aligned", None)  # the map's own alignment count is already in the summary
    details = {"per_query": loc.pop("per_query", {}), "skipped": loc.pop("queries_skipped", [])}
    return {**loc, "localization": details}


def write_summary(out: Path, summary: Mapping[str, Any]) -> None:
    """``out/summary.json`` (NaN as null), the mark of a finished map."""
    (out / "summary.json").write_text(json.dumps(_jsonable(summary), indent=2) + "\n")


def build_map(
    inputs: MapInputs,
    extractor: Extractor,
    matcher: Matcher,
    out: Path,
    opts: MapOptions,
    *,
    metric: str = "l2",
) -> dict[str, Any]:
    """Map ``inputs`` with ``extractor``'s features and ``matcher``'s matches; write the stage files and
    ``summary.json`` into ``out``; return the summary.

    Raises:
        ConfigError: ``out`` holds a finished map and ``opts.overwrite`` is false.
        DataError: fewer than two readable images.
    """
    out = Path(out)
    if (out / "summary.json").exists() and not opts.overwrite:
        raise ConfigError(f"{out} already holds a map (summary.json); {OVERWRITE_HINT}")
    # nothing of an old map may stay beside the new one, should it reconstruct nothing; a folder that holds no map
    # (no summary.json, no database.db) keeps its sub-folders, whatever their names
    if opts.overwrite and ((out / "summary.json").exists() or (out / "database.db").exists()):
        for stage in ("summary.json", "features.h5", "matches.h5", "pairs.txt", "database.db", "map.png",
                      "reprojections.png"):  # fmt: skip
            (out / stage).unlink(missing_ok=True)
        for folder in ("sparse", "models"):
            shutil.rmtree(out / folder, ignore_errors=True)
    elif opts.overwrite:
        for stage in ("features.h5", "matches.h5"):
            (out / stage).unlink(missing_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    with FeatureCache(out / "features.h5", extractor, hint=OVERWRITE_HINT) as cache:
        prep = prepare_map(inputs, cache, matcher, out, opts, metric=metric)
    _, summary = reconstruct(prep, opts, out, opts.seed)
    write_summary(out, summary)
    return summary
