"""What Lightning and DistillationModule cost over a hand-written PyTorch loop.

The same teacher/student (the demo's TinyCNN), data (synthetic 128x128, batch 8), loss (the module's own
``_loss``), optimizer and schedule, and number of steps, once through ``lightning.Trainer.fit`` (no validation,
checkpointing, logger or progress bar: framework overhead only) and once through a plain loop. Each run is a fresh
subprocess (so peak RSS is its own); the two are alternated ``--reps`` times and the medians compared.

    python benchmarks/bench_overhead.py [--steps 60] [--reps 2]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time


def build():
    from semavoid.data import synthetic_datamodule
    from semavoid.detectors import build_detector
    from semavoid.distill import DistillationModule

    dm = synthetic_datamodule(avoid=["person"], num_train=4000, batch_size=8, seed=0)
    spec = {"name": "tiny_cnn", "width": 16, "weights": "demo-teacher"}
    module = DistillationModule(build_detector(spec), build_detector(spec), optim={"warmup_steps": 10})
    return dm, module


def run_plain(steps: int) -> float:
    dm, module = build()
    cfg = module.configure_optimizers()
    opt, sched = cfg["optimizer"], cfg["lr_scheduler"]["scheduler"]
    module.train()
    loader = iter(dm.train_dataloader())
    start = time.perf_counter()
    for _ in range(steps):
        loss, _ = module._loss(next(loader))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
    return time.perf_counter() - start


def run_lightning(steps: int) -> float:
    import lightning as L

    dm, module = build()
    trainer = L.Trainer(
        max_steps=steps,
        accelerator="cpu",
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        limit_val_batches=0,
        num_sanity_val_steps=0,
    )
    start = time.perf_counter()
    trainer.fit(module, datamodule=dm)
    return time.perf_counter() - start


def child(mode: str, steps: int) -> None:
    seconds = (run_plain if mode == "plain" else run_lightning)(steps)
    rss_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"mode": mode, "seconds": seconds, "rss_mib": rss_mib}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--child", choices=["plain", "lightning"], help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.child, args.steps)
        return
    results: dict[str, list[dict]] = {"plain": [], "lightning": []}
    for _ in range(args.reps):
        for mode in ("plain", "lightning"):
            out = subprocess.run(
                [sys.executable, __file__, "--child", mode, "--steps", str(args.steps)],
                capture_output=True,
                text=True,
                check=True,
            )
            results[mode].append(json.loads(out.stdout.strip().splitlines()[-1]))

    def med(mode: str, key: str) -> float:
        xs = sorted(r[key] for r in results[mode])
        return xs[len(xs) // 2]

    print(
        f"{args.steps} steps, TinyCNN teacher+student, synthetic 128x128 batch 8, median of {args.reps} "
        "alternating subprocess runs each"
    )
    for mode in ("plain", "lightning"):
        print(
            f"  {mode:9s}: {med(mode, 'seconds'):7.2f} s  ({med(mode, 'seconds') / args.steps * 1000:.0f} ms/step), "
            f"peak RSS {med(mode, 'rss_mib'):.0f} MiB"
        )
    print(f"time ratio lightning/plain: {med('lightning', 'seconds') / med('plain', 'seconds'):.3f} (goal <= 1.05)")
    print(f"peak RSS ratio lightning/plain: {med('lightning', 'rss_mib') / med('plain', 'rss_mib'):.3f}")


if __name__ == "__main__":
    main()
