"""``semavoid-footage run=RUN_DIR [out=docs/]``: the figures of a ``data=video`` run, teacher vs its student.

semavoid-footage run=outputs/pedestrians/RUN out=docs/ every=4
semavoid-footage run=RUN photo=astronaut.png annotations=astronaut_person.json
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import hydra
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig

from ..detectors import load_detector
from ..errors import ConfigError, MissingResourceError, SemavoidError
from ..eval.footage import comparison_frame, held_out_frames, photo_report, run_teacher, write_animation
from .common import options, report_and_exit, run_app

__all__ = ["FootageConfig", "footage", "main"]

PROG = "semavoid-footage"


@dataclass
class FootageConfig:
    """Options of ``semavoid-footage`` (the schema of ``conf/footage.yaml``).

    Attributes:
        run: the run directory (``student.pt``, ``video_frames/test``; its ``.hydra/config.yaml`` names the teacher).
        out: output folder; ``None``: the run directory.
        name: the animation's file name: ``.gif``, ``.webp`` or ``.mp4``.
        every: use every n-th held-out frame.
        width: frame width in the animation (pixels).
        k: keypoints drawn per frame.
        fps: frames per second of the animation.
        photo: also measure one photo (e.g. ``astronaut.png``) ...
        annotations: ... with its COCO-format person polygon (the two go together).
    """

    run: str = "???"
    out: str | None = None
    name: str = "pedestrians.gif"
    every: int = 2
    width: int = 336
    k: int = 100
    fps: float = 5.0
    photo: str | None = None
    annotations: str | None = None


ConfigStore.instance().store(name="footage_schema", node=FootageConfig)


def footage(conf: FootageConfig) -> dict[str, Any]:
    """Write the animation (and the photo report's figure) and return the report: the animation's path, its frame
    count and size in bytes, and with ``photo`` the on-mask fractions of :func:`~semavoid.eval.footage.photo_report`."""
    if (conf.photo is None) != (conf.annotations is None):
        raise ConfigError("photo and annotations go together (the photo and its COCO-format person polygon)")
    run = Path(conf.run)
    out = Path(conf.out) if conf.out is not None else run
    if not (run / "student.pt").is_file():
        raise MissingResourceError(f"no student.pt in {run} (the run directory of semavoid +recipe=pedestrians)")
    teacher, student = run_teacher(run), load_detector(run / "student.pt")
    pairs = held_out_frames(run, conf.every, conf.width)
    frames = [comparison_frame(teacher, student, image, mask, conf.k) for image, mask in pairs]
    path = write_animation(frames, out / conf.name, conf.fps)
    report: dict[str, Any] = {"animation": str(path), "frames": len(pairs), "bytes": path.stat().st_size}
    if conf.photo is not None and conf.annotations is not None:
        report["photo"] = photo_report(teacher, student, Path(conf.photo), Path(conf.annotations), out)
    return report


@hydra.main(version_base="1.3", config_path="../conf", config_name="footage")
def _hydra_main(cfg: DictConfig) -> None:
    try:
        print(json.dumps(footage(options(cfg, FootageConfig, f"{PROG} run=outputs/pedestrians/RUN")), indent=1))
    except SemavoidError as exc:
        report_and_exit(PROG, exc)


def main() -> None:
    """Console-script entry point."""
    run_app(PROG, _hydra_main)


if __name__ == "__main__":
    main()
