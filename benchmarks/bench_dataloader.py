"""Does the COCO pipeline keep the training step fed?

Writes a COCO-format set of 640x480 JPEGs (synthetic scenes; person/car polygons traced from their exact label maps),
then measures, on this machine and in this run:
  - loader throughput: images/s of the real pipeline (OpenCV decode, pycocotools mask raster, resize + crop, collate)
    through a DataLoader with ``--workers`` processes;
  - step consumption: images/s of one training step of the Misanthrope module (DeDoDe-L teacher forward + student
    forward/backward/AdamW step) on the same batch size and crop;
and prints the ratio loader/step (>= 1: the loader keeps up).

    python benchmarks/bench_dataloader.py                       # CPU-sized defaults
    python benchmarks/bench_dataloader.py --size 512 --batch 14 --workers 8 --device cuda   # the paper's setting
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from semavoid.data import coco_datamodule
from semavoid.data.synthetic import SceneConfig, render_scene
from semavoid.detectors import build_detector
from semavoid.distill import DistillationModule


def write_dataset(root: Path, n: int) -> tuple[Path, Path]:
    images = root / "images"
    images.mkdir(parents=True)
    cfg = SceneConfig(height=480, width=640, clutter=25, objects=(2, 5))
    anns, recs = [], []
    for i in range(n):
        img, labels = render_scene((123, 0, i), cfg)
        name = f"{i:06d}.jpg"
        cv2.imwrite(str(images / name), (img[..., ::-1] * 255).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 90])
        recs.append({"id": i + 1, "file_name": name, "height": 480, "width": 640})
        for cat_id, label in ((1, 1), (3, 2)):
            contours, _ = cv2.findContours(
                (labels == label).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
            )
            for c in contours:
                if len(c) >= 3:
                    poly = c.reshape(-1, 2).astype(float).ravel().tolist()
                    anns.append(
                        {
                            "id": len(anns) + 1,
                            "image_id": i + 1,
                            "category_id": cat_id,
                            "segmentation": [poly],
                            "iscrowd": 0,
                            "area": float(cv2.contourArea(c)),
                        }
                    )
    ann = root / "instances.json"
    ann.write_text(
        json.dumps(
            {"images": recs, "annotations": anns, "categories": [{"id": 1, "name": "person"}, {"id": 3, "name": "car"}]}
        )
    )
    return images, ann


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--images", type=int, default=48)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--steps", type=int, default=2, help="timed training steps (after one warm-up step)")
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        images, ann = write_dataset(Path(tmp), args.images)
        dm = coco_datamodule(
            images,
            ann,
            images,
            ann,
            avoid=["person"],
            size=args.size,
            batch_size=args.batch,
            num_workers=args.workers,
            cache_dir=tmp,
        )
        loader = dm.train_dataloader()
        it = iter(loader)
        next(it)  # worker start-up is not throughput
        t0, n = time.perf_counter(), 0
        for batch in it:
            n += batch["image"].shape[0]
        load_ips = n / (time.perf_counter() - t0)

        module = DistillationModule(build_detector({"name": "dedode_l"}), build_detector({"name": "dedode_l"}))
        module.to(args.device)
        opt = module.configure_optimizers()["optimizer"]
        batch = {k: v.to(args.device) if torch.is_tensor(v) else v for k, v in batch.items()}
        times = []
        for i in range(args.steps + 1):
            t = time.perf_counter()
            loss, _ = module._loss(batch)
            opt.zero_grad()
            loss.backward()
            opt.step()
            if args.device.startswith("cuda"):
                torch.cuda.synchronize()
            if i:
                times.append(time.perf_counter() - t)
        step_ips = batch["image"].shape[0] / float(np.mean(times))

    print(
        f"machine: {torch.get_num_threads()} torch threads, device {args.device}; {args.images} JPEGs 640x480, "
        f"crop {args.size}, batch {args.batch}, {args.workers} workers"
    )
    print(f"loader      : {load_ips:8.1f} images/s")
    print(f"train step  : {step_ips:8.2f} images/s ({np.mean(times):.2f} s/step, DeDoDe-L teacher + student)")
    print(f"ratio loader/step: {load_ips / step_ips:.1f}x  ({'keeps up' if load_ips >= step_ips else 'TOO SLOW'})")


if __name__ == "__main__":
    main()
