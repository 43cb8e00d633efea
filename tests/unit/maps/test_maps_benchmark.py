"""``+benchmark=sfm``: several methods mapped several times on the embedded courtyard, medians and ranges."""

from __future__ import annotations

import json

import pytest
from hydra import compose, initialize_config_module

from semavoid.errors import ConfigError
from semavoid.eval.core.registry import benchmark_config, get_benchmark
from semavoid.pipelines.evaluate import evaluate


def _cfg(tmp_path, *overrides):
    with initialize_config_module("semavoid.conf", version_base="1.3"):
        return compose("eval", ["+benchmark=sfm", f"paths.output_dir={tmp_path}", *overrides])


@pytest.mark.slow
def test_sfm_compares_methods_over_runs(tmp_path):
    cfg = _cfg(tmp_path, "benchmark.views=8", "benchmark.queries=1", "benchmark.runs=2", "benchmark.max_keypoints=512",
               "benchmark.inversion.enabled=false", "compare=[sift,sift+SN]")  # fmt: skip
    flats = evaluate(cfg)
    assert set(flats) == {"SIFT", "SIFT+SN(oracle)"}
    for label, m in flats.items():
        # incremental mapping is not deterministic: one of the two maps registering every view is the bar
        assert m["registered/max"] == 8 and m["points3D/min"] <= m["points3D"] <= m["points3D/max"]
        assert m["queries"] == 1 and "localization@0.25m,2deg" in m
        runs = sorted(p.name for p in (tmp_path / label).glob("run*"))
        assert runs == ["run0", "run1"]
        assert json.loads((tmp_path / label / "run1" / "summary.json").read_text())["seed"] == 1
    # the oracle +SN filter keeps keypoints off the people (a subpixel keypoint may round onto a mask edge)
    assert flats["SIFT+SN(oracle)"]["points_on_class"] <= 2 < flats["SIFT"]["points_on_class"]
    table = (tmp_path / "comparison.md").read_text()
    assert "points_on_class_range" in table and "pose@0.25m,2deg" in table


@pytest.mark.slow
def test_sfm_inverts_every_map_with_one_attacker_trained_on_other_courtyards(tmp_path, monkeypatch):
    from semavoid.maps import sfm_inversion

    trained = []
    real = sfm_inversion.train_map_attacker
    monkeypatch.setattr(sfm_inversion, "train_map_attacker", lambda *a, **k: trained.append(a) or real(*a, **k))
    sfm_inversion.reset()
    # 16 views: fewer leave the demo teacher's 512 keypoints too few verified pairs on courtyard 1
    small = ["benchmark.views=16", "benchmark.queries=0", "benchmark.runs=1", "benchmark.max_keypoints=512",
             "benchmark.inversion.train_seeds=[1]", "benchmark.inversion.steps=2",
             "benchmark.inversion.base_channels=4", "compare=[demo_teacher,demo_student,orb]"]  # fmt: skip
    flats = evaluate(_cfg(tmp_path, *small))
    assert len(trained) == 1 and len(trained[0][0]) == 1  # one attacker, on the one training courtyard's map
    for label in ("demo-teacher", "demo-student"):
        m = flats[label]
        assert m["inversion_mae_in"] > 0 and m["inversion_mae_out"] > 0 and m["inversion_error_ratio"] > 0, label
        summary = json.loads((tmp_path / label / "run0" / "summary.json").read_text())
        assert summary["inversion_error_ratio"] == pytest.approx(m["inversion_error_ratio"])
    # ORB's 256-bit descriptors are not what the attacker reads: that method's maps are left out, saying why
    assert "inversion_error_ratio" not in flats["ORB"]
    info = json.loads((tmp_path / "ORB" / "info.json").read_text())
    assert "dim descriptors" in str(info)
    assert "inversion_error_ratio" in (tmp_path / "comparison.md").read_text()
    # a rerun in a new process reuses the attacker's checkpoint (the maps themselves are made again)
    ckpt = tmp_path / "demo-teacher" / "attacker" / "attack.ckpt"
    stamp = ckpt.stat().st_mtime_ns
    sfm_inversion.reset()
    again = evaluate(_cfg(tmp_path, *small[:-1], "compare=[demo_teacher]"))
    assert ckpt.stat().st_mtime_ns == stamp and "inversion_error_ratio" in again["demo-teacher"]


def test_sfm_config_is_checked_before_any_work():
    bench = get_benchmark("sfm")
    with pytest.raises(ConfigError, match="source must be one of"):
        benchmark_config(bench, {"source": "colmap"})
    with pytest.raises(ConfigError, match="needs benchmark.root"):
        benchmark_config(bench, {"source": "folder"})
    with pytest.raises(ConfigError, match="unknown option"):
        benchmark_config(bench, {"runz": 3})
    with pytest.raises(ConfigError, match="map.mapper"):
        benchmark_config(bench, {"map": {"mapper": "hierarchical"}})
    with pytest.raises(ConfigError, match="audited courtyard 0"):
        benchmark_config(bench, {"inversion": {"train_seeds": [0, 1]}})
    with pytest.raises(ConfigError, match="multiple of 8"):
        benchmark_config(bench, {"inversion": {"size": [70, 96]}})
    with pytest.raises(ConfigError, match="unknown option"):
        benchmark_config(bench, {"inversion": {"stepz": 3}})


def test_tum_source_reads_frames_and_inverts_the_trajectory(tmp_path):
    import cv2
    import numpy as np
    import pycolmap

    from semavoid.maps.sources import tum_inputs
    from tests.fixtures.maps import tiny_scene

    scene = tiny_scene()
    (tmp_path / "rgb").mkdir()
    lines = []
    for i, (image, R, t) in enumerate(zip(scene.images, scene.rotations, scene.translations)):
        cv2.imwrite(str(tmp_path / "rgb" / f"{i:03d}.png"), image)
        R_wc, c = R.T, -R.T @ t  # TUM stores camera-to-world
        qx, qy, qz, qw = pycolmap.Rotation3d(R_wc).quat
        lines.append(f"{i * 0.1:.1f} {c[0]} {c[1]} {c[2]} {qx} {qy} {qz} {qw}")
    (tmp_path / "groundtruth.txt").write_text("\n".join(lines) + "\n")
    K = scene.K
    inputs = tum_inputs(tmp_path, "", [K[0, 0], K[1, 1], K[0, 2], K[1, 2]], step=2, queries=2, thresholds=())
    assert inputs.names == ["000.png", "002.png", "004.png", "006.png", "008.png"]
    assert inputs.queries == ["001.png", "005.png"]
    R, t = inputs.truth["004.png"]
    assert np.allclose(R, scene.rotations[4]) and np.allclose(t, scene.translations[4])
    assert inputs.intrinsics[2] == K[0, 2] + 0.5  # COLMAP's convention
    with pytest.raises(ConfigError, match="intrinsics"):
        tum_inputs(tmp_path, "", None, step=2, queries=0, thresholds=())


def test_a_failed_run_counts_as_wrong_in_the_medians_and_leaves_the_class_counts_alone():
    from semavoid.maps.benchmark import _aggregate, _scalars

    good = {"registered": 24, "points_on_class": 10, "pose@0.25m,2deg": 1.0, "rotation_error_median": 0.5,
            "localization@0.25m,2deg": 1.0}  # fmt: skip
    failed = {"registered": 0, "pose@0.25m,2deg": 0.0, "localization@0.25m,2deg": 0.0, "aligned": 0}
    m = _aggregate([_scalars(good), _scalars(failed), _scalars(failed)])
    assert m["registered"] == 0 and m["pose@0.25m,2deg"] == 0.0 and m["localization@0.25m,2deg"] == 0.0
    assert m["points_on_class"] == 10 and m["rotation_error_median"] == 0.5  # medians of the runs that have them
