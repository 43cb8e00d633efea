"""The masked KL at the paper's batch (14 x 640x480, float32): semavoid's log-sum-exp loss vs a naive one.

Naive = the paper's steps written literally: softmax, zero the mask, renormalise, ``F.kl_div(log P_S, P̂_T)``.
Prints forward+backward time of both, measured alternately in one run, and the ratio; then the number of non-finite
losses (NaN or inf) each gives on adversarial batches: all-masked images, teacher mass only on the mask, student
logits so spread that P_S underflows to 0 on the teacher's support, and float16 inputs.

    python benchmarks/bench_loss.py [--reps 10] [--batch 14] [--height 480] [--width 640]
"""

from __future__ import annotations

import argparse
import time

import torch
import torch.nn.functional as F

from semavoid.losses import masked_distillation_kl


def naive_kl(t: torch.Tensor, s: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    pt = torch.softmax(t.flatten(1), dim=1) * (~m.flatten(1))
    pt = pt / pt.sum(dim=1, keepdim=True)
    ps = torch.softmax(s.flatten(1), dim=1)
    return F.kl_div(ps.log(), pt, reduction="batchmean")


def timed(fn, t, s, m) -> float:
    s = s.detach().requires_grad_(True)
    start = time.perf_counter()
    fn(t, s, m).backward()
    return time.perf_counter() - start


def adversarial(
    b: int, h: int, w: int, gen: torch.Generator
) -> list[tuple[str, torch.Tensor, torch.Tensor, torch.Tensor]]:
    t, s = torch.randn(b, 1, h, w, generator=gen), torch.randn(b, 1, h, w, generator=gen)
    m = torch.rand(b, h, w, generator=gen) > 0.7
    all_masked = m.clone()
    all_masked[0] = True
    t_on_mask = t.clone()
    t_on_mask[0] = torch.where(m[0], torch.zeros_like(t[0, 0]), torch.full_like(t[0, 0], float("-inf")))
    spread = s * 1e4  # softmax underflows to exactly 0 almost everywhere
    return [
        ("one image all masked", t, s, all_masked),
        ("teacher mass only on the mask", t_on_mask, s, m),
        ("student logits x 1e4", t, spread, m),
        ("float16 inputs x 1e3", (t * 1e3).half(), (s * 1e3).half(), m),
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=10)
    ap.add_argument("--batch", type=int, default=14)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--width", type=int, default=640)
    args = ap.parse_args()
    gen = torch.Generator().manual_seed(0)
    b, h, w = args.batch, args.height, args.width
    t, s = torch.randn(b, 1, h, w, generator=gen) * 5, torch.randn(b, 1, h, w, generator=gen) * 5
    m = torch.rand(b, h, w, generator=gen) > 0.8
    for fn in (masked_distillation_kl, naive_kl):  # warm-up
        timed(fn, t, s, m)
    ours, naive = [], []
    for _ in range(args.reps):  # alternate, so both see the same machine state
        ours.append(timed(masked_distillation_kl, t, s, m))
        naive.append(timed(naive_kl, t, s, m))
    med = lambda xs: sorted(xs)[len(xs) // 2]  # noqa: E731
    print(
        f"machine: {torch.get_num_threads()} torch threads; batch {b} x {h}x{w}, float32, forward+backward, "
        f"median of {args.reps}"
    )
    print(f"semavoid masked_distillation_kl: {1000 * med(ours):8.1f} ms")
    print(f"naive softmax/mask/renorm/kl_div: {1000 * med(naive):8.1f} ms")
    print(f"ratio semavoid/naive: {med(ours) / med(naive):.2f}")
    print("non-finite losses on adversarial batches (semavoid | naive):")
    bad_ours = bad_naive = 0
    for name, ta, sa, ma in adversarial(b, h, w, gen):
        a = not torch.isfinite(masked_distillation_kl(ta, sa, ma)).item()
        n = not torch.isfinite(naive_kl(ta, sa, ma)).item()
        bad_ours, bad_naive = bad_ours + a, bad_naive + n
        print(f"  {name:32s} {'NaN/inf' if a else 'finite':8s} | {'NaN/inf' if n else 'finite'}")
    print(f"total non-finite: semavoid {bad_ours} | naive {bad_naive}")


if __name__ == "__main__":
    main()
