"""What privacy costs at inference: the base detector vs the distilled student vs the base + a segmentation pass.

The distilled student has the base detector's architecture, so its cost is the base's by construction: the ratio
should print 1.00 +- 0.03 (measurement noise). ``+SN`` runs a segmentation network on every image and filters the
keypoints with its mask: by default YOLOv8n-seg (the smallest of the paper's +SN family) built from its architecture
file when ultralytics is installed, else semavoid's LiteSegNet; both untrained (latency does not depend on the
weights; ``--sn yolov8n-seg.pt`` times real weights). Each
configuration runs in a fresh subprocess (its own peak RSS); configurations alternate ``--reps`` times and medians
are compared. Also the base detector's throughput at two batch sizes.

DISK, ALIKED and XFeat (one network for keypoints and descriptors) are timed through kornia's own extraction
(``DISK.forward``, ``ALIKED.forward``, ``XFeat.detectAndCompute``), in one process, base and distilled alternating
on the same image: the base is kornia's class with random weights (seed 0) or ``--weights BASE``; the distilled
student is made as semavoid makes it (copied from the teacher, ``--steps`` Lightning steps of DistillationModule
with ``--trainable``), exported with ``export_state_dict`` and loaded strictly back into kornia's class
(``--weights BASE STUDENT``: two files, no training). ``--detector shared`` runs all three.

    python benchmarks/bench_inference.py [--detector dedode_l] [--size 240 320] [--images 4] [--reps 3] [--sn lite]
    python benchmarks/bench_inference.py --detector shared [--size 256 256] [--reps 15] [--aliked-model aliked-t16]
        [--trainable all] [--steps 3] [--threads 1]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import resource
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

SHARED = ("disk", "aliked", "xfeat")  # timed through kornia's own extraction (shared_run)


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


def kornia_extractor(name: str, a: argparse.Namespace):
    """kornia's own model for ``name``, the module semavoid's exported weights load into, and its extraction."""
    import kornia.feature as KF

    k = a.keypoints
    if name == "disk":
        disk = KF.DISK()
        return disk, disk, lambda x: disk(x, n=k, pad_if_not_divisible=True)
    if name == "aliked":
        aliked = KF.ALIKED(a.aliked_model, max_num_keypoints=k)
        return aliked, aliked, aliked
    xfeat = KF.XFeat(top_k=k, detection_threshold=a.xfeat_threshold)
    return xfeat, xfeat.net, xfeat.detectAndCompute


def n_keypoints(features: list) -> int:
    """Keypoints of the first image of kornia's output (``DISKFeatures``, ``ALIKEDFeatures`` or XFeat's dicts)."""
    f = features[0]
    return int((f["keypoints"] if isinstance(f, dict) else f.keypoints).shape[0])


def distilled_files(name: str, a: argparse.Namespace, tmp: Path) -> tuple[Path, Path, str]:
    """The base's and the distilled student's weight files as semavoid exports them, and how the student was made."""
    if a.weights and len(a.weights) == 2:
        return Path(a.weights[0]), Path(a.weights[1]), f"weights {a.weights[0]} vs {a.weights[1]}"
    import lightning as L
    import torch

    from semavoid.data import synthetic_datamodule
    from semavoid.detectors import build_detector
    from semavoid.detectors.export import export_state_dict
    from semavoid.distill import DistillationModule

    spec = {"name": name, **({"model_name": a.aliked_model} if name == "aliked" else {})}
    torch.manual_seed(0)
    teacher = build_detector({**spec, **({"weights": a.weights[0]} if a.weights else {})})
    # as semavoid's training makes it: the student copied from the teacher, then DistillationModule's steps
    module = DistillationModule(teacher, build_detector(spec), trainable=a.trainable, optim={"warmup_steps": 0})
    dm = synthetic_datamodule(size=64, num_train=2 * a.steps, num_val=2, num_test=2, batch_size=2, clutter=3)
    trainer = L.Trainer(accelerator="cpu", max_steps=a.steps, limit_val_batches=0, logger=False,
                        enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False)  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the frozen teacher's eval mode, the module's own batch transfer
        trainer.fit(module, datamodule=dm)
    base = export_state_dict(teacher, spec, tmp / "base")[0]
    student = export_state_dict(module.student, spec, tmp / "student")[0]
    what = f"weights {a.weights[0]}" if a.weights else "random weights"
    return base, student, f"{what}; student: {a.steps} steps, trainable={a.trainable}"


def shared_run(name: str, a: argparse.Namespace) -> dict:
    """Base and distilled latency of kornia's extraction, alternating on one batch; per-run seconds and counts."""
    import numpy as np
    import torch

    from semavoid.io.weights import extract_state_dict, read_state_dict

    torch.set_flush_denormal(True)  # denormal activations of random weights would make timing weight-dependent
    models = {}
    with tempfile.TemporaryDirectory() as tmp:
        base, student, what = distilled_files(name, a, Path(tmp))
        for role, path in (("base", base), ("distilled", student)):
            model, target, extract = kornia_extractor(name, a)
            target.load_state_dict(extract_state_dict(read_state_dict(path)), strict=True)  # DISK's release wraps it
            models[role] = (model.eval(), extract)
    sb, sd = (models[r][0].state_dict() for r in ("base", "distilled"))
    changed = sum(not torch.equal(sb[k], sd[k]) for k in sb)
    rng = np.random.default_rng(0)
    images = rng.integers(0, 256, (a.images, *a.size, 3), dtype=np.uint8)
    x = torch.from_numpy(images).permute(0, 3, 1, 2).float() / 255
    times: dict[str, list[float]] = {"base": [], "distilled": []}
    cpu: dict[str, list[float]] = {"base": [], "distilled": []}  # process CPU time: less hit by other jobs
    with torch.inference_mode():
        counts = {role: n_keypoints(extract(x)) for role, (_, extract) in models.items()}  # also the warm-up
        for rep in range(a.reps):
            for role in ("base", "distilled") if rep % 2 == 0 else ("distilled", "base"):
                start, start_cpu = time.perf_counter(), time.process_time()
                models[role][1](x)
                times[role].append(time.perf_counter() - start)
                cpu[role].append(time.process_time() - start_cpu)
    return {"name": name, "what": what, "changed": f"{changed} of {len(sb)}", "counts": counts, "times": times,
            "cpu": cpu}  # fmt: skip


def shared_report(r: dict, a: argparse.Namespace) -> float:
    """Print one detector's figures; return its distilled/base ratio of medians."""
    q = lambda xs, f: sorted(xs)[min(len(xs) - 1, int(f * len(xs)))]  # noqa: E731
    t = r["times"]
    pairs = [s / b for b, s in zip(t["base"], t["distilled"])]
    ratio = q(t["distilled"], 0.5) / q(t["base"], 0.5)
    model = f" {a.aliked_model}" if r["name"] == "aliked" else ""
    print(f"{r['name']}{model} via kornia ({r['what']}; {r['changed']} tensors differ from the base) at "
          f"{a.images}x3x{a.size[0]}x{a.size[1]}, up to {a.keypoints} keypoints, median of {a.reps} "
          "alternating runs")  # fmt: skip
    for role in ("base", "distilled"):
        xs = t[role]
        print(f"  {role:9s} {1000 * q(xs, 0.5):8.1f} ms (min {1000 * min(xs):.1f}, max {1000 * max(xs):.1f}), "
              f"{r['counts'][role]} keypoints")  # fmt: skip
    c = r["cpu"]
    print(f"  distilled/base latency ratio: {ratio:.3f} (target 1.00 +- 0.05); per-pair ratios median "
          f"{q(pairs, 0.5):.3f}, quartiles {q(pairs, 0.25):.3f}-{q(pairs, 0.75):.3f}; fastest runs "
          f"{min(t['distilled']) / min(t['base']):.3f}; CPU time {q(c['distilled'], 0.5) / q(c['base'], 0.5):.3f} "
          f"({1000 * q(c['base'], 0.5):.1f} vs {1000 * q(c['distilled'], 0.5):.1f} ms)")  # fmt: skip
    return ratio


def shared_main(a: argparse.Namespace) -> None:
    import torch

    if a.xfeat_threshold is None:  # random cell logits give every pixel about 1/65 < kornia's 0.05: no keypoint
        a.xfeat_threshold = 0.05 if a.weights else 0.0
    names = SHARED if a.detector == "shared" else (a.detector,)
    ratios = {n: shared_report(shared_run(n, a), a) for n in names}
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; XFeat threshold {a.xfeat_threshold}")
    print("distilled/base: " + ", ".join(f"{n} {v:.3f}" for n, v in ratios.items()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--detector", default="dedode_l", help=f"a detector name, or shared = {', '.join(SHARED)}")
    ap.add_argument("--size", type=int, nargs=2, metavar=("H", "W"), help="default 240 320 (shared: 256 256)")
    ap.add_argument("--images", type=int, help="default 4 (shared: 1, the batch size)")
    ap.add_argument("--reps", type=int, help="default 3 subprocess runs (shared: 15 timed runs each)")
    ap.add_argument("--batches", type=int, nargs=2, default=(1, 4))
    ap.add_argument(
        "--weights", nargs="+", metavar="FILE", help="BASE STUDENT; default: random (demo weights for tiny_cnn). "
        "shared: BASE alone trains the student from it"
    )  # fmt: skip
    ap.add_argument("--keypoints", type=int, default=2048, help="shared: kornia's keypoint budget")
    ap.add_argument("--aliked-model", default="aliked-t16", help="shared: kornia's ALIKED model name")
    ap.add_argument("--xfeat-threshold", type=float, help="shared: default kornia's 0.05 (0 for random weights)")
    ap.add_argument("--trainable", default="all", choices=("all", "detection_head"), help="shared: the student's")
    ap.add_argument("--steps", type=int, default=3, help="shared: training steps of the student")
    ap.add_argument("--threads", type=int, help="torch threads (default: torch's); 1 on a CPU shared with other jobs")
    ap.add_argument("--sn", help="lite, or an ultralytics model (default: yolov8n-seg.yaml with ultralytics)")
    ap.add_argument("--child", nargs=2, metavar=("MODE", "BATCH"))
    a = ap.parse_args()
    shared = a.detector == "shared" or a.detector in SHARED
    a.size = a.size or ((256, 256) if shared else (240, 320))
    a.images = a.images or (1 if shared else 4)
    a.reps = a.reps or (15 if shared else 3)
    if a.weights and len(a.weights) != 2 and not (shared and len(a.weights) == 1):
        ap.error("--weights takes BASE STUDENT (shared detectors: also BASE alone)")
    if a.threads:
        import torch

        torch.set_num_threads(a.threads)
    if shared:
        shared_main(a)
        return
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
            cmd += ["--threads", str(a.threads)] if a.threads else []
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
