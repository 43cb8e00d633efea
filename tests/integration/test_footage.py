"""semavoid-footage (semavoid.eval.footage): the teacher-vs-student animation of a video run's held-out frames and
the one-photo check, on a run directory the test writes (held-out frames, masks, an exported student, the run's
Hydra config)."""

from __future__ import annotations

import json
import subprocess

import cv2
import numpy as np
import pytest
import torch

from semavoid.cli.common import options
from semavoid.cli.footage import FootageConfig, footage
from semavoid.detectors import build_detector
from semavoid.errors import ConfigError, MissingResourceError
from semavoid.eval.footage import comparison_frame, photo_avoidance, run_teacher, write_animation
from semavoid.io.weights import spec_sidecar
from tests.conftest import compose_command

skdata = pytest.importorskip("skimage.data")

TINY = {"name": "tiny_cnn", "width": 4}


def _photo(h: int = 64, w: int = 96) -> np.ndarray:
    return np.ascontiguousarray(cv2.resize(skdata.astronaut(), (w, h), interpolation=cv2.INTER_AREA))


def _disk_mask(h: int = 64, w: int = 96) -> np.ndarray:
    mask = np.zeros((h, w), np.uint8)
    cv2.circle(mask, (w // 3, h // 2), h // 4, 1, -1)
    return mask.astype(bool)


def main(*overrides: str) -> dict:
    """``semavoid-footage OVERRIDES`` in this process: the config composed as the command does, then run."""
    return footage(options(compose_command("footage", list(overrides)), FootageConfig, "run=..."))


def _detector(seed: int):
    torch.manual_seed(seed)
    return build_detector(TINY).eval()


@pytest.fixture
def run_dir(tmp_path):
    """A data=video run as the footage tool reads it: test frames + masks, student.pt + sidecar, .hydra/config."""
    root = tmp_path / "run"
    for sub in ("images", "masks"):
        (root / "video_frames" / "test" / sub).mkdir(parents=True)
    photo, mask = _photo(96, 128), _disk_mask(96, 128)
    for i in range(3):
        frame = np.roll(photo, 7 * i, axis=1)
        name = f"vtest_{i:06d}.png"
        cv2.imwrite(str(root / "video_frames" / "test" / "images" / name), frame[..., ::-1])
        cv2.imwrite(str(root / "video_frames" / "test" / "masks" / name), np.roll(mask, 7 * i, axis=1) * 255)
    torch.save(_detector(1).state_dict(), root / "student.pt")
    spec_sidecar(root / "student.pt").write_text(json.dumps(TINY))
    (root / ".hydra").mkdir()
    (root / ".hydra" / "config.yaml").write_text("teacher:\n  name: tiny_cnn\n  width: 4\n  weights: null\n")
    return root


def test_comparison_frame_puts_teacher_and_student_side_by_side():
    image, mask = _photo(), _disk_mask()
    panel = comparison_frame(_detector(0), _detector(1), image, mask, k=20)
    assert panel.dtype == np.uint8 and panel.ndim == 3 and panel.shape[2] == 3
    assert panel.shape[1] >= 2 * image.shape[1] and panel.shape[0] > image.shape[0]  # two tiles under their titles


def test_photo_avoidance_of_a_detector_against_itself():
    det = _detector(0)
    image, mask = _photo(), _disk_mask()
    stats = photo_avoidance(det, det, image, mask, [8, 32])
    for k in (8, 32):
        assert stats[f"teacher_on_mask@{k}"] == stats[f"student_on_mask@{k}"]
        assert stats[f"kept@{k}"] == pytest.approx(1.0)
    empty = photo_avoidance(det, det, image, np.zeros_like(mask), [8])
    assert empty["teacher_on_mask@8"] == 0.0


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_write_animation_round_trips_through_opencv(tmp_path, suffix):
    frames = [np.full((32, 48, 3), 40 * i, np.uint8) for i in range(4)]
    path = write_animation(frames, tmp_path / f"anim{suffix}", fps=4)
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == 4


def test_run_teacher_follows_the_runs_config(run_dir, tmp_path):
    teacher = run_teacher(run_dir)
    assert type(teacher).__name__ == "TinyCNN" and teacher.width == 4
    assert run_teacher(tmp_path).width == 16  # no Hydra config: the shipped demo teacher


def test_main_writes_the_animation_and_the_photo_report(run_dir, tmp_path):
    photo = tmp_path / "portrait.png"
    image, mask = _photo(128, 128), _disk_mask(128, 128)
    cv2.imwrite(str(photo), image[..., ::-1])
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    polygon = [float(v) for v in contours[0].reshape(-1)]
    coco = {
        "images": [{"id": 1, "file_name": photo.name, "height": 128, "width": 128}],
        "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "segmentation": [polygon], "iscrowd": 0,
                         "area": float(mask.sum()), "bbox": [0, 0, 1, 1]}],
        "categories": [{"id": 1, "name": "person"}],
    }  # fmt: skip
    annotations = tmp_path / "portrait_person.json"
    annotations.write_text(json.dumps(coco))
    out = tmp_path / "figures"
    report = main(f"run={run_dir}", f"out={out}", "every=1", "width=64", "k=10", f"photo={photo}",
                  f"annotations={annotations}")  # fmt: skip
    assert report["frames"] == 3 and (out / "pedestrians.gif").stat().st_size == report["bytes"] > 0
    assert report["photo"]["mask_fraction"] == pytest.approx(mask.mean(), abs=0.02)
    assert set(report["photo"]["side_128"]) >= {"teacher_on_mask@16", "student_on_mask@64", "kept@256"}
    assert (out / "portrait_keypoints.png").is_file()


def test_main_names_what_is_missing(run_dir, tmp_path):
    with pytest.raises(MissingResourceError, match="no student.pt"):
        main(f"run={tmp_path}")
    for p in (run_dir / "video_frames" / "test" / "images").glob("*.png"):
        p.unlink()
    with pytest.raises(MissingResourceError, match="no held-out frames"):
        main(f"run={run_dir}")
    with pytest.raises(ConfigError, match="photo and annotations go together"):
        main(f"run={run_dir}", f"photo={tmp_path / 'p.png'}")
    with pytest.raises(ConfigError, match=r"set run=\.\.\."):
        main()


@pytest.mark.slow
def test_the_command_reports_one_line(tmp_path):
    run = subprocess.run(["semavoid-footage", f"run={tmp_path}"], capture_output=True, text=True, cwd=tmp_path)
    expected = (
        f"semavoid-footage: error: no student.pt in {tmp_path} (the run directory of semavoid +recipe=pedestrians)"
    )
    assert run.returncode == 2 and run.stderr == expected + "\n"
