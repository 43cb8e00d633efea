"""data=video and the background-subtraction masks, on a video the test renders: silhouettes walking over a real
photo (scikit-image's coffee cup) seen by a static camera."""

from __future__ import annotations

import logging

import cv2
import numpy as np
import pytest
from omegaconf import OmegaConf

from semavoid.config import parse_train_config
from semavoid.data.video import export_video_folder, probe_video, split_ranges, video_datamodule
from semavoid.errors import ConfigError, DataError, MissingResourceError
from semavoid.masks.background import BackgroundMaskSource
from tests.conftest import compose_config, cpu_trainer

skdata = pytest.importorskip("skimage.data")

H, W = 240, 320
SPLITS = {"train": [0, 24], "val": [28, 34], "test": [38, None]}
SMALL = {"background": {"min_area": 20}, "background_frames": 20, "min_gap": 3}


def render(n: int = 48, size: tuple[int, int] = (H, W), seed: int = 0) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """``n`` RGB ``(H,W,3)`` frames of two textured silhouettes crossing the photo, and their bool ``(H,W)`` masks."""
    h, w = size
    background = cv2.resize(skdata.coffee(), (w, h), interpolation=cv2.INTER_AREA)
    rng = np.random.default_rng(seed)
    frames, masks = [], []
    for t in range(n):
        mask = np.zeros((h, w), np.uint8)
        for j, (y, speed) in enumerate(((0.35, 1.0), (0.6, -0.8))):
            x = int((0.1 + speed * t / n) % 1.0 * w) if speed > 0 else int((0.9 + speed * t / n) % 1.0 * w)
            cy = int(y * h)
            cv2.ellipse(mask, (x, cy), (w // 24, h // 7), 0, 0, 360, j + 1, -1)
            cv2.circle(mask, (x, cy - h // 7 - h // 30), h // 22, j + 1, -1)
        texture = rng.normal(0, 12, (h, w, 3))
        frame = background.astype(np.float32)
        for j in (1, 2):
            colour = np.array(((30, 60, 200), (220, 200, 40))[j - 1], np.float32) + texture
            frame[mask == j] = colour[mask == j]
        frame += rng.normal(0, 2.0, frame.shape)  # sensor noise, so the background is not bit-exact either
        frames.append(np.clip(frame, 0, 255).astype(np.uint8))
        masks.append(mask > 0)
    return frames, masks


def write_video(path, frames: list[np.ndarray]) -> None:
    """MJPG at the highest quality: lossy like real footage, and every OpenCV build writes it."""
    h, w = frames[0].shape[:2]
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (w, h))
    out.set(cv2.VIDEOWRITER_PROP_QUALITY, 100)
    for f in frames:
        out.write(f[..., ::-1])
    out.release()


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    frames, masks = render()
    path = tmp_path_factory.mktemp("video") / "walk.avi"
    write_video(path, frames)
    return path, frames, masks


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max(1, (a | b).sum()))


def test_masks_match_the_rendered_silhouettes(video, tmp_path):
    path, _, truth = video
    manifest = export_video_folder([path], tmp_path, SPLITS, **SMALL)
    written = sorted((tmp_path / "test" / "masks").glob("*.png"))
    assert len(written) == manifest["counts"][str(path)]["test"] == 48 - 38
    scores = [iou(cv2.imread(str(p), cv2.IMREAD_UNCHANGED) == 255, truth[int(p.stem.split("_")[-1])]) for p in written]
    assert min(scores) >= 0.8, scores
    # the same settings again: the files are reused, not rewritten
    stamp = written[0].stat().st_mtime_ns
    assert export_video_folder([path], tmp_path, SPLITS, **SMALL)["key"] == manifest["key"]
    assert written[0].stat().st_mtime_ns == stamp


@pytest.mark.parametrize("method", ["mog2", "knn"])
def test_opencv_subtractors_find_the_silhouettes_too(video, method):
    _, frames, truth = video
    source = BackgroundMaskSource(frames[:40], ["moving"], "moving", method=method, threshold=None, min_area=20)
    scores = [iou(source({"name": "f", "height": H, "width": W, "image": frames[i]}), truth[i]) for i in (40, 44)]
    assert min(scores) >= 0.6, scores  # the learning-rate-0 models are coarser than the median, but find them


def test_split_ranges_are_disjoint_and_apart():
    ranges = split_ranges(100, {"train": [0, 60], "val": [70, 80], "test": [90, None]}, stride=3, min_gap=10)
    sets = [set(r) for r in ranges.values()]
    assert all(not (a & b) for i, a in enumerate(sets) for b in sets[i + 1 :])
    assert max(ranges["train"]) < 60 and min(ranges["val"]) >= 70 and max(ranges["test"]) == 99
    with pytest.raises(ConfigError, match="less than data.min_gap=10"):
        split_ranges(100, {"train": [0, 60], "val": [65, 80], "test": [90, None]}, min_gap=10)
    with pytest.raises(ConfigError, match="exactly"):
        split_ranges(100, {"train": [0, 60], "test": [90, None]})


def test_too_short_a_video_says_how_many_frames_it_has(video, tmp_path):
    path, _, _ = video
    with pytest.raises(DataError, match="has 48 frames"):
        export_video_folder([path], tmp_path, {"train": [0, 30], "val": [40, 50], "test": [60, None]}, **SMALL)


def test_missing_or_unreadable_video_fails_in_one_line(tmp_path):
    with pytest.raises(MissingResourceError, match="opencv-doc") as err:
        probe_video(tmp_path / "vtest.avi")
    assert "\n" not in str(err.value)
    (tmp_path / "junk.avi").write_text("not a video")
    with pytest.raises(DataError, match="cannot read video") as err:
        probe_video(tmp_path / "junk.avi")
    assert "\n" not in str(err.value)


def test_lighting_change_frames_are_counted_and_left_out(tmp_path, caplog):
    frames, _ = render()
    for i in range(40, 44):  # the lights go up: most of the frame changes
        frames[i] = np.clip(frames[i].astype(int) + 90, 0, 255).astype(np.uint8)
    write_video(tmp_path / "lights.avi", frames)
    with caplog.at_level(logging.WARNING, logger="semavoid"):
        manifest = export_video_folder([tmp_path / "lights.avi"], tmp_path / "out", SPLITS, **SMALL)
    counts = manifest["counts"][str(tmp_path / "lights.avi")]
    assert counts["mostly_foreground"] == 4 and counts["test"] == 10 - 4
    assert "left out 4 frame(s)" in caplog.text and "lighting change" in caplog.text


def test_videos_of_different_sizes_train_together(video, tmp_path):
    path, _, _ = video
    frames, _ = render(size=(200, 360), seed=1)
    write_video(tmp_path / "wide.avi", frames)
    dm = video_datamodule([str(path), str(tmp_path / "wide.avi")], SPLITS, tmp_path / "cache", size=64, **SMALL)
    assert len(dm.train_set) == 2 * 24 and len(dm.test_set) == 2 * 10
    batch = next(iter(dm.test_dataloader()))
    assert batch["image"].shape[1:] == (3, 64, 64) and batch["mask"].any()
    source = BackgroundMaskSource(frames[:5], min_area=20)
    with pytest.raises(DataError, match="the background of its video is"):
        source({"name": "x", "height": H, "width": W, "image": np.zeros((H, W, 3), np.uint8)})


def test_unknown_class_and_background_option_fail_before_export(video, tmp_path):
    path, _, _ = video
    with pytest.raises(ConfigError, match="valid: \\['person'\\]"):
        video_datamodule(str(path), SPLITS, tmp_path, avoid=["car"])
    with pytest.raises(ConfigError, match="unknown data.background option"):
        export_video_folder([path], tmp_path, SPLITS, background={"treshold": 3})


@pytest.mark.slow
def test_pedestrians_recipe_trains_on_a_video(video, tmp_path):
    from semavoid.cli.common import instantiate_config
    from semavoid.detectors import build_detector
    from semavoid.distill.module import DistillationModule

    path, _, _ = video
    overrides = ["+recipe=pedestrians", f"data.video={path}", "data.size=32", "data.batch_size=4", "data.min_gap=3",
                 "data.background.min_area=20", "data.background_frames=20", "data.splits.train=[0,24]",
                 "data.splits.val=[28,34]", "data.splits.test=[38,null]"]  # fmt: skip
    cfg = compose_config(overrides, str(tmp_path))
    parse_train_config(cfg)
    dm = instantiate_config(cfg.data)
    teacher = build_detector(OmegaConf.to_container(cfg.teacher, resolve=True))
    student = build_detector(OmegaConf.to_container(cfg.teacher, resolve=True))
    # the recipe's objective (mass, preservation and peak terms) and schedule
    loss, optim = (OmegaConf.to_container(cfg[k], resolve=True) for k in ("loss", "optim"))
    module = DistillationModule(teacher, student, loss=loss, optim=optim)
    assert module.loss_cfg.preserve_keypoints == 256 and module.loss_cfg.mass_form == "log"
    assert module.loss_cfg.peak_weight > 0 and module.loss_cfg.peak_keypoints == 128
    trainer = cpu_trainer(tmp_path, max_steps=2)
    trainer.fit(module, datamodule=dm)
    assert trainer.global_step == 2
    assert (tmp_path / "video_frames" / "manifest.json").is_file()
