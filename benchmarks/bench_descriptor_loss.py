"""What the descriptor-preservation term costs a training step: plain KL vs KL + descriptor term, same batches.

One full step of ``semavoid.DistillationModule`` as Lightning runs it (the module's ``optimizer_step`` with a closure
of its ``training_step``, ``zero_grad`` and ``backward``; ``training_step`` runs the teacher without gradients, the
student, the masked KL and, with ``loss.descriptor_weight > 0``, the descriptor term on both detectors' ``dense()``
maps), for ``descriptor_weight`` 0 (plain KL) and 1 (``cosine`` and ``l2``) at each ``loss.descriptor_samples`` of
``--samples`` (0 = the dense term). Each configuration has its own module, student copied from the same teacher
(random weights, seed 0), and its own AdamW from ``configure_optimizers``; the configurations alternate on the same
synthetic batches (rotated order, after one warm-up step each) and the medians are compared: goal ratio <= 1.10.
Also counts the ``dense()`` calls of a step (none with the plain KL), and sets each sampled term beside the dense one
on the first batch (the mean and spread of ``--draws`` estimates) for a student the plain KL moved away from the
teacher (``--drift-steps`` steps at ``--drift-lr``, no warm-up).

    python benchmarks/bench_descriptor_loss.py [--detectors disk aliked xfeat tiny_shared] [--batch 2] [--size 128]
        [--reps 7] [--samples 1024 0] [--aliked-model aliked-t16] [--trainable all] [--threads 1]
"""

from __future__ import annotations

import argparse
import time
import warnings

import torch

from semavoid.data import synthetic_datamodule
from semavoid.detectors import DETECTORS, Detector, build_detector
from semavoid.distill import DistillationModule
from semavoid.distill.student import descriptor_stride
from semavoid.losses import cell_mask, descriptor_distillation


def modes(samples: list[int]) -> dict[str, dict]:
    """The plain KL, then ``cosine`` and ``l2`` at each ``loss.descriptor_samples`` (0 = the dense term)."""
    out = {"kl": {"descriptor_weight": 0.0}}
    for n in samples:
        for kind in ("cosine", "l2"):
            out[f"{kind} {n or 'dense'}"] = {"descriptor_weight": 1.0, "descriptor": kind, "descriptor_samples": n}
    return out


class DenseCalls:
    """Counts the ``dense()`` calls of a detector (wraps the bound method on the instance)."""

    def __init__(self, detector: Detector):
        self.n, self._dense = 0, detector.dense
        detector.dense = self

    def __call__(self, images: torch.Tensor):
        self.n += 1
        return self._dense(images)


def spec(name: str, a: argparse.Namespace) -> dict:
    """The detector config of ``name`` (ALIKED with ``--aliked-model``)."""
    return {"name": name, **({"model_name": a.aliked_model} if name == "aliked" else {})}


def modules(name: str, a: argparse.Namespace) -> dict[str, tuple[DistillationModule, torch.optim.Optimizer]]:
    """One module per configuration, each student copied from one teacher, with the module's own optimizer."""
    torch.manual_seed(0)
    teacher = build_detector(spec(name, a))
    out = {}
    for mode, loss in modes(a.samples).items():
        # a teacher per module (same weights): the dense() counters must see one configuration's calls only
        t = build_detector(spec(name, a))
        t.load_state_dict(teacher.state_dict())
        m = DistillationModule(t, build_detector(spec(name, a)), loss=loss, trainable=a.trainable)
        out[mode] = (m, m.configure_optimizers()["optimizer"])
    return out


def step(module: DistillationModule, opt: torch.optim.Optimizer, batch: dict, i: int) -> tuple[float, float]:
    """One optimizer step the way Lightning's automatic optimisation drives the module; wall and CPU seconds."""

    def closure() -> torch.Tensor:
        loss = module.training_step(batch, i)
        opt.zero_grad()
        loss.backward()
        return loss

    start, start_cpu = time.perf_counter(), time.process_time()
    module.optimizer_step(0, i, opt, closure)
    return time.perf_counter() - start, time.process_time() - start_cpu


def run(name: str, a: argparse.Namespace, batches: list[dict]) -> dict:
    """Per-configuration step times (wall, CPU) over ``a.reps`` rotated rounds, and dense() calls per step."""
    mods = modules(name, a)
    calls = {mode: (DenseCalls(m.teacher), DenseCalls(m.student)) for mode, (m, _) in mods.items()}
    for m, opt in mods.values():  # warm-up: allocator, kernels, optimizer state
        m.train()
        step(m, opt, batches[0], 0)
    per_step = {mode: f"{c[0].n}/{c[1].n}" for mode, c in calls.items()}
    names = list(mods)
    wall: dict[str, list[float]] = {mode: [] for mode in names}
    cpu: dict[str, list[float]] = {mode: [] for mode in names}
    for rep in range(a.reps):
        k = rep % len(names)
        for mode in names[k:] + names[:k]:  # rotate the order: no configuration always goes first
            m, opt = mods[mode]
            w, c = step(m, opt, batches[1 + rep], 1 + rep)
            wall[mode].append(w)
            cpu[mode].append(c)
    return {"wall": wall, "cpu": cpu, "dense_calls": per_step}


def spread(name: str, a: argparse.Namespace, batches: list[dict]) -> None:
    """Print each sampled term's mean and spread over ``a.draws`` draws beside the dense term, on a student that the
    plain KL moved for ``a.drift_steps`` steps at learning rate ``a.drift_lr`` (the drift the term is there for)."""
    torch.manual_seed(0)
    m = DistillationModule(build_detector(spec(name, a)), build_detector(spec(name, a)), trainable=a.trainable,
                           optim={"lr": a.drift_lr, "warmup_steps": 0})  # fmt: skip
    opt = m.configure_optimizers()["optimizer"]
    m.train()
    for i in range(a.drift_steps):
        step(m, opt, batches[i % len(batches)], i)
    images, mask = batches[0]["image"], batches[0]["mask"]
    with torch.no_grad():
        (_, t), (_, s) = m.teacher.dense(images), m.student.eval().dense(images)
    stride = descriptor_stride(m.student, images.shape[-2:], s)
    cells = int((~cell_mask(mask, s.shape[-2:], stride)).sum())
    g = torch.Generator().manual_seed(0)
    for kind in ("cosine", "l2"):
        dense = descriptor_distillation(s, t, mask, kind, stride=stride)
        line = f"  {kind}, student after {a.drift_steps} KL steps: dense {dense:.4g} over {cells} unmasked cells"
        for n in (n for n in a.samples if n):
            est = torch.stack([descriptor_distillation(s, t, mask, kind, stride=stride, samples=n, generator=g)
                               for _ in range(a.draws)])  # fmt: skip
            line += (f"; {n}: mean {est.mean():.4g} ({100 * (est.mean() / dense - 1):+.2f}%), "
                     f"std {100 * est.std() / dense:.2f}%")  # fmt: skip
        print(line)


def report(name: str, r: dict) -> dict[str, float]:
    """Print one detector's figures; return the median ratios to the plain KL."""
    q = lambda xs, f: sorted(xs)[min(len(xs) - 1, int(f * len(xs)))]  # noqa: E731
    wall, cpu = r["wall"], r["cpu"]
    calls = ", ".join(f"{k} {v}" for k, v in r["dense_calls"].items())
    print(f"{name}: dense() calls in one step (teacher/student): {calls}")
    ratios = {}
    for mode, xs in wall.items():
        line = f"  {mode:12s} {1000 * q(xs, 0.5):8.1f} ms/step (min {1000 * min(xs):.1f}, max {1000 * max(xs):.1f})"
        if mode != "kl":
            ratios[mode] = q(xs, 0.5) / q(wall["kl"], 0.5)
            pairs = [s / b for b, s in zip(wall["kl"], xs)]
            line += (f"  ratio {ratios[mode]:.3f} (per-round quartiles {q(pairs, 0.25):.3f}-{q(pairs, 0.75):.3f}; "
                     f"CPU time {q(cpu[mode], 0.5) / q(cpu['kl'], 0.5):.3f})")  # fmt: skip
        print(line)
    return ratios


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--detectors", nargs="+", default=["disk", "aliked", "xfeat", "tiny_shared"])
    ap.add_argument("--batch", type=int, default=2)
    ap.add_argument("--size", type=int, default=128, help="square synthetic scenes (a multiple of 32)")
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--aliked-model", default="aliked-t16")
    ap.add_argument("--trainable", default="all", choices=("all", "detection_head"))
    ap.add_argument("--samples", type=int, nargs="+", default=[1024, 0],
                    help="loss.descriptor_samples of the descriptor rows (0 = the dense term)")  # fmt: skip
    ap.add_argument("--drift-steps", type=int, default=4, help="plain-KL steps of the student the draws are tried on")
    ap.add_argument("--drift-lr", type=float, default=1e-3, help="their learning rate (no warm-up)")
    ap.add_argument("--draws", type=int, default=64, help="sampled estimates set beside the dense term (0 = none)")
    ap.add_argument("--threads", type=int, help="torch threads (default: torch's); 1 on a CPU shared with other jobs")
    a = ap.parse_args()
    if a.threads:
        torch.set_num_threads(a.threads)
    torch.set_flush_denormal(True)  # denormal activations of random weights would make timing weight-dependent
    dm = synthetic_datamodule(size=a.size, num_train=a.batch * (a.reps + 1), num_val=2, num_test=2, batch_size=a.batch)
    dm.setup("fit")
    batches = list(dm.train_dataloader())[: a.reps + 1]
    if len(batches) < a.reps + 1:
        raise SystemExit(f"{len(batches)} batches for {a.reps} reps + 1 warm-up")
    print(f"{torch.get_num_threads()} torch threads, torch {torch.__version__}; batch {a.batch} x {a.size}x{a.size} "
          f"synthetic scenes (person masked), trainable={a.trainable}, random weights; median of {a.reps} rotated "
          "rounds after 1 warm-up step each")  # fmt: skip
    summary = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # self.log outside a Trainer says so on every call
        for name in a.detectors:
            if name not in DETECTORS:
                print(f"{name}: not a registered detector, skipped")
                continue
            summary[name] = report(name, run(name, a, batches))
            if a.draws and any(a.samples):
                spread(name, a, batches)
    print("step-time ratio to plain KL (goal <= 1.10): " + "; ".join(
        f"{n} " + ", ".join(f"{m} {v:.3f}" for m, v in r.items()) for n, r in summary.items()))  # fmt: skip


if __name__ == "__main__":
    main()
