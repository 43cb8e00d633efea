"""Map inversion on the embedded courtyards at the paper's two budgets, with the paper's attack protocol.

One attacker per budget is trained on the teacher's maps of courtyards ``--train-seeds`` (the paper trains InvSfM on
DeDoDe's features and applies it to both detectors), then reconstructs every registered view of the teacher's and
the student's maps of courtyards ``--audit-seeds``; ``--protocol adaptive`` trains one attacker per method on that
method's own maps instead. Budgets as in docs/maps.md: HKT 296 keypoints (1.07% of 192x144, ``mnn_ratio``), LKT 75
(0.27%, plain ``mnn``: the ratio test leaves the tiny detectors too few matches at 75). The scenes and maps are
written under ``--out`` and reused by a rerun (delete a map's folder to rebuild it). Prints one table row per budget
and method, and each method's error ratio over the teacher's. With ``--protocol fixed`` the teacher's maps
filtered by the exact masks (``demo_teacher+SN``, an oracle) are audited too: the gap of a detector that never
fires on people, under the same attacker (``--no-oracle`` leaves them out).

    python benchmarks/bench_map_inversion.py --out DIR [--train-seeds 4-27] [--audit-seeds 0-3] [--steps 4000]
        [--size 72,96]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from hydra import compose, initialize_config_module

from semavoid.maps.folder import write_scene
from semavoid.maps.inversion import invert_maps, read_map
from semavoid.maps.scene import render_multiview_scene
from semavoid.pipelines.map import make_map

BUDGETS = {"hkt": (296, "mnn_ratio"), "lkt": (75, "mnn")}
METHODS = ("demo_teacher", "demo_student")
# the teacher's maps with the keypoints on people dropped by the exact masks (+SN with an oracle segmentation):
# what a detector that never fires on people would leave, the ceiling of the student's gap under this attacker
ORACLE = "demo_teacher+SN"


def seeds(text: str) -> list[int]:
    """``4-27`` or ``0,1,2``."""
    if "-" in text:
        lo, hi = map(int, text.split("-"))
        return list(range(lo, hi + 1))
    return [int(s) for s in text.split(",")]


def the_map(out: Path, method: str, budget: str, seed: int):
    """The method's map of courtyard ``seed`` at ``budget`` (built on first use); None if COLMAP made none."""
    root = out / f"courtyard{seed}"
    if not (root / "images").is_dir():
        write_scene(render_multiview_scene(seed), root)
    folder = out / "maps" / f"{method}-{budget}-s{seed}"
    if not (folder / "summary.json").exists():
        kp, matcher = BUDGETS[budget]
        name, sn = method.removesuffix("+SN"), method.endswith("+SN")
        overrides = [f"images={root}", f"features={name}", f"sn={str(sn).lower()}", f"output={folder}",
                     f"max_keypoints={kp}", f"matcher={matcher}", "map.overwrite=true"]  # fmt: skip
        with initialize_config_module("semavoid.conf", version_base="1.3"):
            make_map(compose("map", overrides))
    return read_map(folder, root) if (folder / "sparse" / "0").is_dir() else None


def run_budget(args: argparse.Namespace, budget: str) -> dict[str, dict]:
    """The audit of both methods' maps at ``budget``: method -> :func:`invert_maps` figures."""
    methods = (*METHODS, ORACLE) if args.protocol == "fixed" and not args.no_oracle else METHODS
    audited = {m: [v for s in seeds(args.audit_seeds) if (v := the_map(args.out, m, budget, s))] for m in methods}
    trainers = {m: "demo_teacher" if args.protocol == "fixed" else m for m in methods}
    size = tuple(int(v) for v in args.size.split(","))
    options = dict(steps=args.steps, size=size, colour=not args.no_colour, batch_size=args.batch_size)
    results = {}
    for trainer in dict.fromkeys(trainers.values()):
        train = [v for s in seeds(args.train_seeds) if (v := the_map(args.out, trainer, budget, s))]
        groups = {m: audited[m] for m, t in trainers.items() if t == trainer}
        results |= invert_maps(groups, train, **options)
    return results


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--train-seeds", default="4-27")
    ap.add_argument("--audit-seeds", default="0-3")
    ap.add_argument("--budgets", default="hkt,lkt")
    ap.add_argument("--protocol", choices=("fixed", "adaptive"), default="fixed")
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--batch-size", type=int, default=4)
    ap.add_argument("--size", default="72,96", help="H,W every view is inverted at (multiples of 8)")
    ap.add_argument("--no-colour", action="store_true", help="descriptors only, without the points' RGB")
    ap.add_argument("--no-oracle", action="store_true", help="leave out the teacher+SN(oracle) maps")
    args = ap.parse_args()
    print("| budget | features | views | points per view | on person | MAE in / out | SSIM in / out | error ratio |")
    print("|---|---|---:|---:|---:|---|---|---:|")
    for budget in args.budgets.split(","):
        w, c = time.perf_counter(), time.process_time()
        res = run_budget(args, budget)
        for m, r in res.items():
            print(f"| {budget.upper()} ({BUDGETS[budget][0]} kp) | {m} | {r['views']} | {r['points']:.0f} | "
                  f"{100 * r['points_in_mask']:.1f}% | {r['mae_in']:.3f} / {r['mae_out']:.3f} | "
                  f"{r['ssim_in']:.3f} / {r['ssim_out']:.3f} | {r['error_ratio']:.2f} |")  # fmt: skip
        gaps = {m: r["error_ratio"] / res["demo_teacher"]["error_ratio"] for m, r in res.items() if m != METHODS[0]}
        seconds = (time.perf_counter() - w, time.process_time() - c)
        print(f"{budget}: error ratio / the teacher's: " + ", ".join(f"{m} {g:.3f}" for m, g in gaps.items())
              + f"; {seconds[0]:.0f} s wall ({seconds[1]:.0f} s CPU)")  # fmt: skip
        (args.out / f"inversion-{budget}-{args.protocol}-{args.size.replace(',', 'x')}-{args.steps}.json").write_text(
            json.dumps({m: {k: v for k, v in r.items() if k != "per_view"} for m, r in res.items()}, indent=1)
        )


if __name__ == "__main__":
    main()
