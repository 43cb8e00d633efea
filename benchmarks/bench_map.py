"""semavoid-map beside COLMAP's own SIFT pipeline on the same images, stage by stage, in one run.

COLMAP: ``pycolmap.extract_features`` (SIFT), ``match_exhaustive`` (matching and verification) and
``incremental_mapping``. semavoid: the feature method's extraction into features.h5, semavoid-map's matcher
(``mnn_ratio``) into matches.h5, the database import plus COLMAP's verification, and the same incremental mapper.
Both get the folder's known intrinsics, kept fixed (without ``intrinsics.txt``: COLMAP's guess from each image's
EXIF and size, refined by bundle adjustment), and the same thread count. Prints wall and CPU seconds of each
stage, the ratio semavoid / COLMAP, and both maps' statistics (and, on the embedded courtyard, their pose errors).

    python benchmarks/bench_map.py [--features demo_teacher] [--images DIR] [--max-keypoints 512] [--threads 2]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import pycolmap
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from semavoid.eval.core.cache import FeatureCache
from semavoid.eval.matching.matchers import build_matcher
from semavoid.features import PlainExtractor, build_features
from semavoid.maps.build import MapOptions, prepare_map
from semavoid.maps.colmap import reader_options, run_mapper
from semavoid.maps.folder import read_map_folder, write_scene
from semavoid.maps.scene import render_multiview_scene
from semavoid.maps.stages import extract_all
from semavoid.maps.stats import map_statistics, pose_errors

THRESHOLDS = [(0.25, 2.0), (0.5, 5.0), (5.0, 10.0)]


@contextmanager
def timed(store: dict, name: str):
    w, c = time.perf_counter(), time.process_time()
    yield
    store[name] = (time.perf_counter() - w, time.process_time() - c)


def colmap_sift(inputs, work: Path, max_keypoints: int, threads: int) -> tuple[dict, object]:
    """COLMAP's SIFT pipeline; stage times and the largest model."""
    times: dict = {}
    db = work / "colmap.db"
    reader = reader_options(inputs.intrinsics)  # as semavoid-map imports the images
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.num_threads = threads
    extraction.sift.max_num_features = max_keypoints
    with timed(times, "features"):
        pycolmap.extract_features(db, inputs.image_dir, inputs.names, pycolmap.CameraMode.AUTO, reader, extraction,
                                  device=pycolmap.Device.cpu)  # fmt: skip
    with timed(times, "matching + verification"):
        pycolmap.match_exhaustive(db, device=pycolmap.Device.cpu)
    opts = pycolmap.IncrementalPipelineOptions()
    opts.num_threads, opts.random_seed = threads, 0
    if inputs.intrinsics is not None:
        opts.ba_refine_focal_length = opts.ba_refine_principal_point = opts.ba_refine_extra_params = False
    with timed(times, "mapping"):
        models = pycolmap.incremental_mapping(db, inputs.image_dir, work / "colmap_models", opts)
    return times, max(models.values(), key=lambda r: r.num_reg_images()) if models else None


def semavoid_map(
    inputs, work: Path, features: str, max_keypoints: int, threads: int, overrides: dict | None = None
) -> tuple[dict, object, dict]:
    """semavoid's stages with the named feature method (``overrides``: keys of its config); stage times, the
    largest model and the features of every image."""
    with initialize_config_module("semavoid.conf", version_base="1.3"):
        cfg = compose("map", [f"features={features}", "images=.", "output=."])
    spec = OmegaConf.to_container(cfg.features, resolve=True) | (overrides or {}) | {"max_keypoints": max_keypoints}
    method = build_features(spec)
    matcher = build_matcher(OmegaConf.to_container(cfg.matcher, resolve=True), method, spec)  # as semavoid-map
    times: dict = {}
    out = work / "semavoid"
    out.mkdir(parents=True)
    opts = MapOptions()
    with FeatureCache(out / "features.h5", PlainExtractor(method)) as cache:
        with timed(times, "features"):
            extract_all(cache, inputs.image_dir, inputs.names, {})
        with timed(times, "matching + verification"):  # the features come back from features.h5
            prep = prepare_map(inputs, cache, matcher, out, opts, metric=method.metric)
    with timed(times, "mapping"):  # the mapper alone: semavoid-map's pictures and summary come after it
        rec = run_mapper(prep.database, inputs.image_dir, out / "models", seed=0,
                         fixed_intrinsics=inputs.intrinsics is not None, num_threads=threads)  # fmt: skip
    return times, rec, prep.features


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--features", default="demo_teacher")
    ap.add_argument("--images", default="", help="a map folder; default: the embedded courtyard (seed 0)")
    ap.add_argument("--max-keypoints", type=int, default=512)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        root = Path(args.images) if args.images else write_scene(render_multiview_scene(0), work / "courtyard")
        inputs = read_map_folder(root, thresholds=THRESHOLDS).inputs
        inputs.queries = []
        t_colmap, r_colmap = colmap_sift(inputs, work, args.max_keypoints, args.threads)
        t_ours, r_ours, _ = semavoid_map(inputs, work, args.features, args.max_keypoints, args.threads)
        print(f"{len(inputs.names)} images, {args.max_keypoints} keypoints, {args.threads} threads")
        print(f"| stage | COLMAP SIFT wall (CPU) s | semavoid {args.features} wall (CPU) s | ratio wall |")
        print("|---|---:|---:|---:|")
        for stage in t_colmap:
            (wc, cc), (wo, co) = t_colmap[stage], t_ours[stage]
            print(f"| {stage} | {wc:.2f} ({cc:.2f}) | {wo:.2f} ({co:.2f}) | {wo / max(wc, 1e-9):.2f} |")
        for name, rec in (("COLMAP SIFT", r_colmap), (f"semavoid {args.features}", r_ours)):
            stats = map_statistics(rec, len(inputs.names))
            truth = {n: inputs.truth[n] for n in inputs.names if n in inputs.truth}  # the mapped images only
            if rec is not None and truth:
                stats |= pose_errors(rec, truth, *zip(*THRESHOLDS))
            print(name, json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in stats.items()}))


if __name__ == "__main__":
    main()
