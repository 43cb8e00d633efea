"""What limits a map's reprojection error on the embedded courtyard: the pipeline, whole pixels, or the detector.

Every row maps the 24 views of courtyard seed 0 with COLMAP's incremental mapper, the scene's known intrinsics kept
fixed, and reports COLMAP's mean reprojection error; the rows differ only in the correspondences COLMAP is given:

- ``exact``: points of the scene's planes projected into every view with the true cameras (tracks of 3+ views);
- ``exact, whole pixels``: the same projections rounded to the nearest pixel (what a perfect detector without
  subpixel positions gives);
- ``exact + noise``: the projections with Gaussian noise of ``--noise`` px per axis, then also rounded: a detector
  whose positions jitter that much, with perfect subpixel positions and with whole pixels;
- ``<method> refine=<r>, true matches``: the method's keypoints, each pair matched by the ground truth (mutual
  nearest to the true position, under 1 px), so no descriptor mismatch enters the map: localisation alone;
- ``<method> refine=<r>, semavoid-map``: the same keypoints matched by semavoid-map's matcher: the map the command
  makes.

Each row gives COLMAP's mean reprojection error (over points, of each point's mean) and, over every observation, the
median error and the share above 1 px.

    python benchmarks/bench_map_floor.py [--features demo_teacher] [--max-keypoints 512] [--noise 0.42] [--threads 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_map import semavoid_map

from semavoid.maps import colmap
from semavoid.maps.folder import read_map_folder, write_scene
from semavoid.maps.pairs import exhaustive_pairs, write_pairs
from semavoid.maps.scene import MultiViewScene, render_multiview_scene
from semavoid.maps.stats import map_statistics
from semavoid.maps.truth import true_positions

Tracks = dict[str, np.ndarray]


def exact_tracks(scene: MultiViewScene, names: list[str], per_view: int, rng: np.random.Generator) -> list[Tracks]:
    """Tracks of plane points seen in 3+ views: ``per_view`` random subpixel points of each view, projected."""
    h, w = scene.surfaces[0].shape
    tracks = []
    for a, name in enumerate(names):
        kp = np.c_[rng.uniform(2, w - 3, per_view), rng.uniform(2, h - 3, per_view)]
        seen = {b: true_positions(scene, a, b, kp) for b in range(len(names)) if b != a}
        for i in range(per_view):
            t = {name: kp[i]}
            t |= {names[b]: p[i] for b, p in seen.items() if np.isfinite(p[i]).all()}
            if len(t) >= 3:
                tracks.append(t)
    return tracks


def from_tracks(tracks: list[Tracks], names: list[str], whole: bool, noise: float = 0.0) -> tuple[dict, dict]:
    """Keypoints per image and matches per pair of ``tracks``, with Gaussian ``noise`` [px] per axis (seeded), then
    rounded to pixels if ``whole``."""
    rng = np.random.default_rng(1)
    kps: dict[str, list] = {n: [] for n in names}
    index = []
    for t in tracks:
        index.append({n: len(kps[n]) for n in t})
        for n, xy in t.items():
            xy = xy + rng.normal(0.0, noise, 2) if noise else xy
            kps[n].append(np.rint(xy) if whole else xy)
    matches = {}
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            m = [(d[a], d[b]) for d in index if a in d and b in d]
            if m:
                matches[(a, b)] = np.array(m)
    return {n: np.array(v, np.float32).reshape(-1, 2) for n, v in kps.items()}, matches


def true_matches(scene: MultiViewScene, names: list[str], kps: dict[str, np.ndarray]) -> dict:
    """Each pair's mutual nearest keypoints to the true positions, under 1 px."""
    matches = {}
    for a in range(len(names)):
        for b in range(a + 1, len(names)):
            ka, kb = kps[names[a]], kps[names[b]]
            d = np.linalg.norm(true_positions(scene, a, b, ka)[:, None] - kb[None], axis=2)
            d = np.where(np.isnan(d), np.inf, d)
            j, i = d.argmin(1), d.argmin(0)
            ok = (i[j] == np.arange(len(ka))) & (d[np.arange(len(ka)), j] < 1.0)
            if ok.any():
                matches[(names[a], names[b])] = np.c_[np.nonzero(ok)[0], j[ok]]
    return matches


def map_of(inputs, work: Path, tag: str, kps: dict, matches: dict, threads: int):
    """COLMAP's map of the given keypoints and matches (known intrinsics, kept fixed)."""
    db = work / f"{tag}.db"
    colmap.import_database(db, inputs.image_dir, kps, matches, intrinsics=inputs.intrinsics)
    write_pairs(work / "pairs.txt", exhaustive_pairs(inputs.names))
    colmap.verify_pairs(db, work / "pairs.txt")
    return colmap.run_mapper(db, inputs.image_dir, work / tag, fixed_intrinsics=True, num_threads=threads)


def observation_errors(rec) -> np.ndarray:
    """The reprojection error [px] of every observation of ``rec`` (COLMAP's mean is over points, of their means)."""
    errors = []
    for point in rec.points3D.values():
        for el in point.track.elements:
            image = rec.images[el.image_id]
            xy = image.points2D[el.point2D_idx].xy
            errors.append(np.linalg.norm(np.asarray(image.project_point(point.xyz)) - xy))
    return np.asarray(errors)


def row(label: str, rec, n: int, seconds: tuple[float, float]) -> None:
    s, e = map_statistics(rec, n), observation_errors(rec)
    print(f"| {label} | {s['registered']}/{n} | {s['points3D']} | {s['track_length']:.1f} | "
          f"{s['reprojection_error']:.3f} | {np.median(e):.3f} | {(e > 1).mean():.1%} | "
          f"{seconds[0]:.1f} ({seconds[1]:.1f}) |")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--features", default="demo_teacher")
    ap.add_argument("--max-keypoints", type=int, default=512)
    ap.add_argument("--noise", type=float, default=0.42, help="px per axis of the noisy exact rows")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    scene = render_multiview_scene(0)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        inputs = read_map_folder(write_scene(scene, work / "courtyard")).inputs
        names, n = inputs.names, len(inputs.names)
        print("| correspondences | registered | points | track length | reprojection error [px] | observations: "
              "median [px] | over 1 px | wall (CPU) s |")  # fmt: skip
        print("|---|---:|---:|---:|---:|---:|---:|---:|")
        tracks = exact_tracks(scene, names, 60, np.random.default_rng(0))
        for noise, whole in ((0.0, False), (0.0, True), (args.noise, False), (args.noise, True)):
            w, c = time.perf_counter(), time.process_time()
            kps, matches = from_tracks(tracks, names, whole, noise)
            rec = map_of(inputs, work, f"exact{noise}{int(whole)}", kps, matches, args.threads)
            label = "exact" + (f" + noise {noise} px" if noise else "") + (", whole pixels" if whole else "")
            row(label, rec, n, (time.perf_counter() - w, time.process_time() - c))
        for refine in ("none", "quadratic", "softargmax"):
            w, c = time.perf_counter(), time.process_time()
            _, rec, feats = semavoid_map(inputs, work / refine, args.features, args.max_keypoints, args.threads,
                                         {"refine": refine})  # fmt: skip
            seconds = (time.perf_counter() - w, time.process_time() - c)
            kps = {k: feats[k].keypoints for k in names}
            w, c = time.perf_counter(), time.process_time()
            truth_rec = map_of(inputs, work, f"true_{refine}", kps, true_matches(scene, names, kps), args.threads)
            label = f"{args.features} refine={refine}"
            row(f"{label}, true matches", truth_rec, n, (time.perf_counter() - w, time.process_time() - c))
            row(f"{label}, semavoid-map", rec, n, seconds)


if __name__ == "__main__":
    main()
