"""Relative pose over groups of pairs: acc@t (the paper's "mAA") vs maa@t (IMC's) per group and pooled, the IMC 2021
preset of the paper (per scene, every pair, 8000 keypoints) and several Wild-SLAM-style sequences in one run."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from omegaconf import OmegaConf

from semavoid.errors import ConfigError
from semavoid.eval.core.cache import FeatureCache
from semavoid.eval.core.registry import benchmark_config, get_benchmark
from semavoid.eval.relpose.benchmark import run_relpose
from semavoid.eval.relpose.metrics import relpose_metrics
from semavoid.eval.relpose.trajectory import sequence_name
from tests.conftest import compose_eval
from tests.unit.eval.test_relpose import K, StubExtractor, rot, scene, tum_line, write_image


def test_acc_is_the_papers_accuracy_and_maa_the_imc_mean_over_thresholds():
    inf = float("inf")
    errs = {"a": [0.5, 3.0, 7.0, inf], "b": [2.0, 12.0]}
    rows = [{"scene": s, "err": e, "err_R": e, "err_t": 0.0, "failed": e == inf} for s, es in errs.items() for e in es]
    m = relpose_metrics(rows, [1, 2.5, 5, 10], grouped=True, headline="scene_mean")
    # acc@t: the fraction below t (strict); maa@t: mean of acc@1..acc@t; only integer t have a maa
    assert (m["acc@10/a"], m["acc@10/b"], m["acc@5/b"], m["acc@2.5/a"]) == (0.75, 0.5, 0.5, 0.25)
    assert m["maa@10/a"] == pytest.approx(0.5) and m["maa@10/b"] == pytest.approx(0.4)  # b: 0,0,.5 x 8 -> 4/10
    assert m["maa@5/a"] == pytest.approx(7 / 20) and m["maa@1/a"] == m["acc@1/a"] == 0.25
    assert "maa@2.5" not in m and "acc@2.5" in m
    # IMC's headline: the mean over scenes; /pooled: over all pairs, the pairs-weighted combination
    assert m["acc@10"] == pytest.approx(0.625) and m["acc@10/pooled"] == pytest.approx(4 / 6)
    assert m["maa@10"] == pytest.approx(0.45) and m["maa@10/pooled"] == pytest.approx(28 / 60)
    assert m["acc@10"] != m["maa@10"]
    assert m["mre"] == 5.0 and m["failed"] == 1 and m["pairs"] == 6 and m["failed/a"] == 1 and m["pairs/b"] == 2
    pooled = relpose_metrics(rows, [1, 5, 10], grouped=True, headline="pooled")
    assert pooled["acc@10"] == pooled["acc@10/pooled"] == pytest.approx(4 / 6)
    flat = relpose_metrics(rows, [1, 5, 10])
    assert flat["acc@10"] == pytest.approx(4 / 6) and not any("/" in k for k in flat)


def _relpose_conf(overrides: list[str], tmp_path):
    cfg = compose_eval(overrides, str(tmp_path / "out"))
    keypoints = OmegaConf.to_container(cfg.features, resolve=True)["max_keypoints"]
    return benchmark_config(get_benchmark("relpose"), OmegaConf.to_container(cfg.benchmark, resolve=True)), keypoints


def write_imc_scene(root, name: str, cams, images: list[int], wrong: int | None = None) -> None:
    """``root/name/set_100`` with images ``im<i>``; the calibration of image ``wrong`` rotated 30 degrees off."""
    base = root / name / "set_100"
    (base / "calibration").mkdir(parents=True)
    for i in images:
        R, t = cams[i]
        write_image(base / "images" / f"im{i}.jpg")
        with h5py.File(base / "calibration" / f"calibration_im{i}.h5", "w") as f:
            f["K"], f["R"], f["T"] = K, (rot([0, 0, 1], 30.0) @ R if i == wrong else R), t.reshape(3, 1)
    # IMC's covisible pairs: one pair only, which the paper's preset must ignore
    (base / "new-vis-pairs").mkdir()
    np.save(base / "new-vis-pairs" / "keys-th-0.1.npy", np.array([f"im{images[0]}-im{images[1]}"]))


def test_imc_paper_preset_scores_every_pair_per_scene_with_8000_keypoints(tmp_path):
    X, cams = scene(3)
    write_imc_scene(tmp_path / "imc", "british_museum", cams, [0, 1, 2])
    write_imc_scene(tmp_path / "imc", "mount_rushmore", cams, [0, 2], wrong=2)
    conf, keypoints = _relpose_conf(["+benchmark=imc2021_paper", f"benchmark.root={tmp_path / 'imc'}"], tmp_path)
    assert (conf.format, conf.imc_pairs, conf.max_keypoints, keypoints) == ("imc", "all", 8000, 8000)
    res = run_relpose(FeatureCache(None, StubExtractor(X, cams)), conf, tmp_path / "out")
    m = res.metrics
    assert m["pairs/british_museum"] == 3 and m["pairs/mount_rushmore"] == 1  # all pairs, not the one covisible
    assert m["acc@10/british_museum"] == 1.0 and m["acc@10/mount_rushmore"] == 0.0
    # the headline is IMC's mean over scenes; /pooled weighs the scenes by their pairs
    assert m["acc@10"] == 0.5 and m["acc@10/pooled"] == 0.75
    assert m["maa@10/british_museum"] == 1.0 and m["maa@10"] == 0.5
    assert res.info["groups"] == ["british_museum", "mount_rushmore"] and res.info["headline"] == "mean over scenes"
    conf.imc_pairs = "covisible"
    covisible = run_relpose(FeatureCache(None, StubExtractor(X, cams)), conf, tmp_path / "out2").metrics
    assert covisible["pairs/british_museum"] == 1


def write_tum_sequence(root, cams, cam_ids: list[int], wrong: int | None = None) -> dict:
    """A TUM-layout sequence ``root/rgb/`` + ``root/groundtruth.txt`` seeing cameras ``cam_ids``; the pose of frame
    ``wrong`` rotated 20 degrees off. Returns ``{image name: camera}`` for the stub."""
    lines = []
    for i, c in enumerate(cam_ids):
        R, t = cams[c]  # world-to-camera; TUM stores camera-to-world
        T_wc = np.eye(4)
        T_wc[:3, :3], T_wc[:3, 3] = R.T, -R.T @ t
        if i == wrong:
            T_wc[:3, :3] = T_wc[:3, :3] @ rot([0, 0, 1], 20.0)
        write_image(root / "rgb" / f"{i:06d}.png")
        lines.append(tum_line(i / 30, T_wc))
    (root / "groundtruth.txt").write_text("\n".join(lines) + "\n")
    return {f"{root.name}/{i:06d}.png": c for i, c in enumerate(cam_ids)}


def test_wildslam_sequences_in_one_run_per_sequence_and_pooled(tmp_path):
    X, cams = scene(4)
    cam_of = write_tum_sequence(tmp_path / "A", cams, [0, 1, 2, 3])
    # B's frames share A's file names but see other cameras: a cache key without the sequence would mix them
    cam_of |= write_tum_sequence(tmp_path / "B", cams, [1, 2, 3], wrong=2)
    seqs = ", ".join(f"{{root: {tmp_path / s / 'rgb'}, trajectory: {tmp_path / s / 'groundtruth.txt'}}}" for s in "AB")
    over = ["+benchmark=wildslam", f"benchmark.sequences=[{seqs}]", "benchmark.intrinsics=[500,500,320,240]"]
    conf, keypoints = _relpose_conf([*over, "benchmark.gap=1", "benchmark.min_baseline=0"], tmp_path)
    assert (conf.format, conf.gap, keypoints) == ("trajectory", 1, 2000)
    res = run_relpose(FeatureCache(None, StubExtractor(X, cams, cam_of=cam_of)), conf, tmp_path / "out")
    m = res.metrics
    assert (m["pairs/A"], m["pairs/B"], m["pairs"]) == (3, 2, 5)
    assert m["acc@10/A"] == 1.0 and m["acc@10/B"] == 0.5
    # pooled: the pairs-weighted combination (3 x 1 + 2 x 0.5) / 5, and the headline of a SLAM table
    pooled = (m["pairs/A"] * m["acc@10/A"] + m["pairs/B"] * m["acc@10/B"]) / m["pairs"]
    assert m["acc@10/pooled"] == m["acc@10"] == pytest.approx(pooled) == pytest.approx(0.8)
    assert m["mre/A"] < 1.0 and m["mre/B"] > 1.0 and {"mte/A", "maa@10/B", "acc@1/pooled"} <= set(m)
    assert {r["name0"].split("/")[0] for r in res.rows} == {"A", "B"}


def test_sequences_are_checked_and_named(tmp_path):
    assert sequence_name(tmp_path / "crowd" / "rgb") == "crowd" and sequence_name(tmp_path / "seq") == "seq"
    for s in "AB":
        (tmp_path / s / "rgb").mkdir(parents=True)
    seq = f"{{root: {tmp_path / 'A' / 'rgb'}, trajectory: t.txt}}"
    with pytest.raises(ConfigError, match=r"trajectry: unknown option; valid keys: \['root', 'trajectory'"):
        _relpose_conf(["+benchmark=wildslam", "benchmark.sequences=[{root: a, trajectry: b}]"], tmp_path)
    conf, _ = _relpose_conf(["+benchmark=wildslam", f"benchmark.sequences=[{seq}, {seq}]"], tmp_path)
    with pytest.raises(ConfigError, match="both named 'A'"):
        run_relpose(FeatureCache(None, StubExtractor(*scene(2))), conf, tmp_path / "out")
    conf, _ = _relpose_conf(["+benchmark=relpose", f"benchmark.sequences=[{seq}]"], tmp_path)
    with pytest.raises(ConfigError, match="sequences is for format=trajectory"):
        run_relpose(FeatureCache(None, StubExtractor(*scene(2))), conf, tmp_path / "out")
    conf, _ = _relpose_conf(["+benchmark=wildslam"], tmp_path)
    with pytest.raises(ConfigError, match=r"needs root, trajectory to be set \(or benchmark.sequences"):
        run_relpose(FeatureCache(None, StubExtractor(*scene(2))), conf, tmp_path / "out")
