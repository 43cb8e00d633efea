"""What privacy costs at inference: the base detector vs the distilled student vs the base + a segmentation pass.

The distilled student has the base detector's architecture, so its cost is the base's by construction: the ratio
should print 1.00 +- 0.03 (measurement noise). ``+SN`` runs a segmentation network on every image and filters the
keypoints with its mask: by default YOLOv8n-seg (the smallest of the paper's +SN family) built from its architecture
file when ultralytics is installed, else semavoid's LiteSegNet; both untrained (latency does not depend on the
weights; ``--sn yolov8n-seg.pt`` times real weights). Each
configuration runs in a fresh subprocess (its own peak RSS); configurations alternate ``--reps`` times and medians
are compared. Also the base detector's throughput at two batch sizes.

    python benchmarks/bench_inference.py [--detector dedode_l] [--size 240 320] [--images 4] [--reps 3] [--sn lite]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import resource
import subprocess
import sys
import time


def segmenter(sn: str):
    """The +SN mask source: ``lite`` (LiteSegNet) or an ultralytics model name, file or architecture file."""
    from semavoid.masks import SegNetMaskSource

    if sn == "lite":
        return SegNetMaskSource(["person"])
    return SegNetMaskSource(["person"], backend="ultralytics", model=sn, cpu_nms_fallback=True)


def child(mode: str, detector: str, h: int, w: int, n: int, batch: int, weights: list[str] | None, sn: str) -> None:
    import numpy as np
    import torch

    from semavoid.detectors import build_detector
    from semavoid.keypoints import select_keypoints

    torch.set_flush_denormal(True)  # denormal activations of random weights would make timing weight-dependent
    torch.manual_seed(0 if mode != "student" else 1)  # without weight files: other random weights, same architecture
    spec = {"name": detector}
    if weights:
        spec["weights"] = weights[1] if mode == "student" else weights[0]
    det = build_detector(spec).eval()
    seg = segmenter(sn) if mode == "base+SN" else None
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for _ in range(n)]

    def run_once(imgs: list) -> None:
        x = torch.from_numpy(np.stack(imgs)).permute(0, 3, 1, 2).float() / 255
        ex = None
        if seg is not None:
            masks = [seg({"name": str(i), "height": h, "width": w, "image": im}) for i, im in enumerate(imgs)]
            ex = torch.from_numpy(np.stack(masks))
        with torch.no_grad():
            select_keypoints(det(x), 2048, nms=3, exclude=ex)

    run_once(images[:batch])  # warm-up (allocator, kernels)
    start, fastest = time.perf_counter(), float("inf")
    for i in range(0, n, batch):
        t = time.perf_counter()
        run_once(images[i : i + batch])
        fastest = min(fastest, (time.perf_counter() - t) / len(images[i : i + batch]))
    per_image = (time.perf_counter() - start) / n
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"mode": mode, "batch": batch, "s_per_image": per_image, "s_per_image_min": fastest,
                      "peak_rss_mib": rss}))  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--detector", default="dedode_l")
    ap.add_argument("--size", type=int, nargs=2, default=(240, 320), metavar=("H", "W"))
    ap.add_argument("--images", type=int, default=4)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--batches", type=int, nargs=2, default=(1, 4))
    ap.add_argument(
        "--weights", nargs=2, metavar=("BASE", "STUDENT"), help="default: random (demo weights for tiny_cnn)"
    )
    ap.add_argument("--sn", help="lite, or an ultralytics model (default: yolov8n-seg.yaml with ultralytics)")
    ap.add_argument("--child", nargs=2, metavar=("MODE", "BATCH"))
    a = ap.parse_args()
    if a.sn is None:
        a.sn = "yolov8n-seg.yaml" if importlib.util.find_spec("ultralytics") else "lite"
    h, w = a.size
    if a.weights is None and a.detector == "tiny_cnn":
        a.weights = ["demo-teacher", "demo-student"]  # a real base detector and its distilled student
    if a.child:
        child(a.child[0], a.detector, h, w, a.images, int(a.child[1]), a.weights, a.sn)
        return
    runs: list[dict] = []
    plan = [("base", 1), ("student", 1), ("base+SN", 1), ("base", a.batches[1])]
    for rep in range(a.reps):
        for mode, batch in plan[rep % 2 :] + plan[: rep % 2]:  # rotate the order: no configuration always goes first
            cmd = [sys.executable, __file__, "--detector", a.detector, "--size", str(h), str(w), "--images",
                   str(a.images), "--sn", a.sn, "--child", mode, str(batch)]  # fmt: skip
            cmd += ["--weights", *a.weights] if a.weights else []
            out = subprocess.run(cmd, capture_output=True, text=True, check=True)
            runs.append(json.loads(out.stdout.strip().splitlines()[-1]))

    def med(mode: str, batch: int, key: str) -> float:
        vals = sorted(r[key] for r in runs if r["mode"] == mode and r["batch"] == batch)
        return vals[len(vals) // 2]

    base, student, sn = (med(m, 1, "s_per_image") for m in ("base", "student", "base+SN"))
    what = f"weights {a.weights[0]} vs {a.weights[1]}" if a.weights else "random weights"
    print(f"{a.detector} ({what}) at {h}x{w}, {a.images} images, medians of {a.reps} alternating subprocess runs each")
    for m in ("base", "student", "base+SN"):
        print(f"  {m:8s} batch 1: {1000 * med(m, 1, 's_per_image'):8.1f} ms/image, peak RSS "
              f"{med(m, 1, 'peak_rss_mib'):7.0f} MiB")  # fmt: skip
    b = a.batches[1]
    print(f"  base     batch {b}: {1000 * med('base', b, 's_per_image'):8.1f} ms/image "
          f"({1 / med('base', b, 's_per_image'):.2f} vs {1 / base:.2f} images/s at batch 1)")  # fmt: skip
    print(f"distilled/base latency ratio: {student / base:.3f} (same architecture: 1.00 +- 0.03 expected)")
    fast = {
        m: min(r["s_per_image_min"] for r in runs if r["mode"] == m and r["batch"] == 1) for m in ("base", "student")
    }
    print(f"  from the fastest batch of all runs (CPU steal only ever adds time): {fast['student'] / fast['base']:.3f}")
    net = "semavoid's LiteSegNet" if a.sn == "lite" else f"ultralytics {a.sn}"
    if a.sn == "lite" or a.sn.endswith((".yaml", ".yml")):
        net += ", UNTRAINED (random weights: the latency is real, the masks are not)"
    print(f"+SN masks: {net}")
    print(f"+SN overhead: {sn / base:.3f}x the base latency ({100 * (sn / base - 1):+.1f}%), peak RSS ratio "
          f"{med('base+SN', 1, 'peak_rss_mib') / med('base', 1, 'peak_rss_mib'):.3f}")  # fmt: skip


if __name__ == "__main__":
    main()
