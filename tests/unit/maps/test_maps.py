"""Maps: features -> COLMAP database -> verified matches -> a reconstruction, and what the summary counts."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pycolmap
import pytest

from semavoid.errors import ConfigError, DataError
from semavoid.eval.matching.matchers import MutualNNMatcher
from semavoid.features import Features
from semavoid.maps import colmap
from semavoid.maps.build import MapOptions, build_map
from semavoid.maps.folder import read_map_folder, write_scene
from semavoid.maps.matches import MAX_HLOC_KEYPOINTS, open_matches, pair_key, read_matches, write_matches
from semavoid.maps.pairs import make_pairs, read_pairs, sequential_pairs, write_pairs
from semavoid.maps.stages import match_all, match_scores
from semavoid.maps.stats import align_sim3, class_statistics
from tests.fixtures.maps import TINY_THRESHOLDS, ProjectedPoints, map_tiny

THRESHOLDS = TINY_THRESHOLDS


def test_pairs_exhaustive_sequential_and_hloc_file(tmp_path):
    names = [f"{i}.png" for i in range(5)]
    assert len(make_pairs(names, "exhaustive")) == 10
    assert sequential_pairs(names, 2) == [("0.png", "1.png"), ("0.png", "2.png"), ("1.png", "2.png"),
                                          ("1.png", "3.png"), ("2.png", "3.png"), ("2.png", "4.png"),
                                          ("3.png", "4.png")]  # fmt: skip
    write_pairs(tmp_path / "p.txt", [("0.png", "1.png"), ("1.png", "0.png"), ("2.png", "2.png")])
    assert read_pairs(tmp_path / "p.txt", names) == [("0.png", "1.png")]  # duplicates and self-pairs dropped
    (tmp_path / "bad.txt").write_text("0.png 9.png\n")
    with pytest.raises(DataError, match="9.png"):
        read_pairs(tmp_path / "bad.txt", names)
    with pytest.raises(ConfigError, match="valid: exhaustive, sequential, file"):
        make_pairs(names, "vocab")


def test_matches_round_trip_in_hlocs_layout(tmp_path):
    with open_matches(tmp_path / "m.h5", "id") as f:
        write_matches(f, "a/x.png", "b.png", np.array([[0, 3], [2, 1]]), np.array([0.9, 0.5]), 4)
    with h5py.File(tmp_path / "m.h5") as f:
        g = f[pair_key("a/x.png", "b.png")]
        assert pair_key("a/x.png", "b.png") == "a-x.png/b.png"
        assert g["matches0"].dtype == np.int16 and list(g["matches0"][()]) == [3, -1, 1, -1]
        assert g["matching_scores0"].dtype == np.float16
        pairs, scores = read_matches(f, "a/x.png", "b.png")
    assert pairs.tolist() == [[0, 3], [2, 1]] and np.allclose(scores, [0.9, 0.5], atol=1e-3)
    with pytest.raises(ConfigError, match="other settings"):
        open_matches(tmp_path / "m.h5", "another matcher")
    with open_matches(tmp_path / "m.h5", "id") as f, pytest.raises(DataError, match="int16"):
        write_matches(f, "c", "d", np.zeros((0, 2), int), np.zeros(0), MAX_HLOC_KEYPOINTS + 1)


def test_a_pair_is_matched_again_when_its_features_change(tmp_path):
    def features(n, seed):
        rng = np.random.default_rng(seed)
        d = rng.normal(size=(8, n)).astype(np.float32)
        return Features(rng.uniform(0, 50, (n, 2)).astype(np.float32), np.ones(n, np.float32), d)

    class Counting(MutualNNMatcher):
        calls = 0

        def match(self, *args):
            Counting.calls += 1
            return super().match(*args)

    sizes, pairs = {"a": (64, 64), "b": (64, 64)}, [("a", "b")]
    five = {"a": features(5, 0), "b": features(5, 0)}
    assert len(match_all(five, sizes, pairs, Counting(), "l2", "id", tmp_path)[("a", "b")]) == 5
    match_all(five, sizes, pairs, Counting(), "l2", "id", tmp_path)
    assert Counting.calls == 1  # the same features: read back from matches.h5
    three = {"a": features(3, 1), "b": features(3, 1)}  # the images extracted anew, e.g. after an edit
    again = match_all(three, sizes, pairs, Counting(), "l2", "id", tmp_path)[("a", "b")]
    assert Counting.calls == 2 and len(again) == 3 and again.max() < 3
    with pytest.raises(ConfigError, match="map.overwrite=true"):  # another matcher's file: semavoid-map's advice
        match_all(three, sizes, pairs, Counting(), "l2", "another matcher", tmp_path)
    with pytest.raises(ConfigError, match="benchmark.map.overwrite=true"):  # or the caller's
        match_all(three, sizes, pairs, Counting(), "l2", "another matcher", tmp_path, "benchmark.map.overwrite=true")


def test_match_scores_are_descriptor_similarities():
    d = np.eye(3, dtype=np.float32)
    f0 = Features(np.zeros((3, 2), np.float32), np.ones(3, np.float32), d)
    f1 = Features(np.zeros((3, 2), np.float32), np.ones(3, np.float32), d[:, [1, 0, 2]])
    assert match_scores(f0, f1, np.array([[0, 1], [0, 0]]), "l2").tolist() == [1.0, 0.0]
    b = np.array([[0b1111_0000], [0]], np.uint8)
    fb = Features(np.zeros((2, 2), np.float32), np.ones(2, np.float32), b.T.copy())
    assert match_scores(fb, fb, np.array([[0, 0]]), "hamming").tolist() == [1.0]


def test_exact_correspondences_give_the_true_cameras(scene, scene_dir, tmp_path):
    s = map_tiny(scene, scene_dir, tmp_path / "map")
    assert s["registered"] == s["images"] == 8  # the queries stay out of the map
    assert s["reprojection_error"] < 1e-3 and s["rotation_error_median"] < 1e-3
    assert s["position_error_median"] < 1e-3 and s["pose@0.05m,0.5deg"] == 1.0
    rec = pycolmap.Reconstruction(tmp_path / "map" / "sparse" / "0")
    assert rec.num_reg_images() == 8 and rec.num_points3D() == s["points3D"]
    saved = json.loads((tmp_path / "map" / "summary.json").read_text())
    assert saved["registered"] == 8 and saved["unregistered"] == {}
    assert s["queries"] == 2 and s["localized"] == 1.0 and s["localization@0.05m,0.5deg"] == 1.0


def test_pixel_shift_applied_the_wrong_way_makes_the_map_worse(scene, scene_dir, tmp_path, monkeypatch):
    right = map_tiny(scene, scene_dir, tmp_path / "right", queries=False)
    monkeypatch.setattr(colmap, "COLMAP_PIXEL_OFFSET", -0.5)  # the intrinsics (intrinsics.txt) stay correct
    wrong = map_tiny(scene, scene_dir, tmp_path / "wrong", queries=False)
    assert wrong["reprojection_error"] > 100 * right["reprojection_error"]
    # one pixel off with fixed intrinsics is about 1 / f rad (0.34 deg at f = 166 px) at the image border
    assert wrong["rotation_error_median"] > 0.03 > 100 * right["rotation_error_median"]


def test_points_on_the_class_of_a_hand_builtmap_tiny():
    rec = pycolmap.Reconstruction()
    cam = pycolmap.Camera(model="PINHOLE", width=10, height=10, params=[10, 10, 5, 5], camera_id=1)
    rec.add_camera_with_trivial_rig(cam)
    masks = {}
    for i in (1, 2):
        img = pycolmap.Image(name=f"{i}.png", keypoints=np.array([[2.5, 2.5], [7.5, 7.5]]), camera_id=1, image_id=i)
        rec.add_image_with_trivial_frame(img, pycolmap.Rigid3d())
        masks[f"{i}.png"] = np.zeros((10, 10), bool)
    masks["1.png"][2, 2] = True  # COLMAP's (2.5, 2.5) is semavoid's pixel (2, 2)
    masks["2.png"][2, 2] = True
    masks["2.png"][7, 7] = True
    on = pycolmap.Track()
    on.add_element(1, 0)
    on.add_element(2, 0)
    half = pycolmap.Track()
    half.add_element(1, 1)
    half.add_element(2, 1)
    rec.add_point3D(np.zeros(3), on)
    rec.add_point3D(np.ones(3), half)
    stats = class_statistics(rec, masks)
    assert stats["points_on_class"] == 2  # each has an observation inside
    assert stats["points_mostly_on_class"] == 1  # one of two observations is not a majority
    assert stats["observations_on_class"] == 3
    assert stats["per_image"] == {"1.png": {"observations": 2, "on_class": 1}, "2.png": {"observations": 2,
                                                                                        "on_class": 2}}  # fmt: skip


def test_sim3_alignment_recovers_a_known_similarity():
    rng = np.random.default_rng(0)
    R_gt = np.array([np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(5)])
    R_gt *= np.linalg.det(R_gt)[:, None, None]
    c_gt = rng.normal(size=(5, 3))
    A = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    A *= np.linalg.det(A)
    c_est = (c_gt - 1.0) @ A / 2.0  # x_gt = 2 A x_est + 1
    s, R, t = align_sim3(R_gt @ A, c_est, R_gt, c_gt)
    assert s == pytest.approx(2.0) and np.allclose(R, A) and np.allclose(t, 1.0)


def test_a_finished_map_is_refused_and_an_interrupted_one_resumes(scene, scene_dir, tmp_path):
    map_tiny(scene, scene_dir, tmp_path / "m")
    with pytest.raises(ConfigError, match="map.overwrite=true"):
        map_tiny(scene, scene_dir, tmp_path / "m")
    (tmp_path / "m" / "summary.json").unlink()  # as a run killed during mapping leaves it
    with h5py.File(tmp_path / "m" / "matches.h5") as f:
        stored = len(f)
    s = map_tiny(scene, scene_dir, tmp_path / "m")
    assert s["registered"] == 8
    with h5py.File(tmp_path / "m" / "matches.h5") as f:
        assert len(f) == stored
    assert map_tiny(scene, scene_dir, tmp_path / "m", overwrite=True)["registered"] == 8
    (tmp_path / "m" / "summary.json").unlink()
    other = read_map_folder(scene_dir).inputs  # another feature method in the unfinished folder: refused, with the key
    with pytest.raises(ConfigError, match="map.overwrite=true"):
        build_map(other, ProjectedPoints(scene, n=300), MutualNNMatcher(), tmp_path / "m", MapOptions())
    # an overwrite that reconstructs nothing leaves nothing of the old map beside its failure
    s = map_tiny(scene, scene_dir, tmp_path / "m", overwrite=True, mapper_options={"min_num_matches": 10**5})
    assert "failure" in s and not (tmp_path / "m" / "sparse").exists() and not (tmp_path / "m" / "map.png").exists()
    project = tmp_path / "project"  # a folder that holds no map: overwrite leaves its sub-folders alone
    (project / "models").mkdir(parents=True)
    (project / "models" / "mine.txt").write_text("not a map\n")
    assert map_tiny(scene, scene_dir, project, overwrite=True)["registered"] == 8
    assert (project / "models" / "mine.txt").is_file()


def test_bad_inputs_are_named_not_crashed(scene, scene_dir, tmp_path):
    broken = write_scene(scene, tmp_path / "broken")
    (broken / "images" / "view_003.png").write_bytes(b"not a png")
    s = map_tiny(scene, broken, tmp_path / "out")
    assert s["skipped"] == ["view_003.png"] and s["registered"] == 7

    class NaNs(ProjectedPoints):
        def __call__(self, image, record):
            f = super().__call__(image, record)
            f.keypoints[0] = np.nan
            return f

    folder = read_map_folder(scene_dir)
    with pytest.raises(DataError, match="NaN"):
        build_map(folder.inputs, NaNs(scene), MutualNNMatcher(), tmp_path / "nan", MapOptions())

    class TooMany(ProjectedPoints):  # more keypoints than hloc's int16 matches0 can index
        def __call__(self, image, record):
            n = MAX_HLOC_KEYPOINTS + 1
            return Features(np.zeros((n, 2), np.float32), np.ones(n, np.float32), np.zeros((32, n), np.float32))

    with pytest.raises(DataError, match=f"{MAX_HLOC_KEYPOINTS + 1} keypoints, more than hloc's int16"):
        build_map(folder.inputs, TooMany(scene), MutualNNMatcher(), tmp_path / "many", MapOptions())
    assert not (tmp_path / "many" / "matches.h5").exists()  # refused before any pair is matched
    import cv2

    small = write_scene(scene, tmp_path / "small_mask")
    mask = small / "masks" / "view_002.png"
    labels = cv2.imread(str(mask), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(mask), cv2.resize(labels, (96, 72), interpolation=cv2.INTER_NEAREST))
    with pytest.raises(DataError, match=r"view_002.png: its class mask is 96x72 px, the image 192x144"):
        map_tiny(scene, small, tmp_path / "small_out")


@pytest.mark.slow
def test_no_reconstruction_says_why(scene, scene_dir, tmp_path):
    class Scrambled(ProjectedPoints):  # every image gets unrelated descriptors: matches are random
        def __call__(self, image, record):
            f = super().__call__(image, record)
            rng = np.random.default_rng(self.index[record["name"]])
            return Features(f.keypoints, f.scores, rng.permutation(f.descriptors.T).T.copy())

    folder = read_map_folder(scene_dir, thresholds=THRESHOLDS)
    s = build_map(folder.inputs, Scrambled(scene), MutualNNMatcher(), tmp_path / "none", MapOptions(min_inliers=30))
    assert s["registered"] == 0 and "COLMAP reconstructed nothing" in s["failure"]
    assert set(s["unregistered"]) == set(folder.inputs.names)
    # a failed map posed no view and localised no query, so that a benchmark's median over runs counts it as wrong;
    # its class counts stay absent (zero points on people would read as the best figure)
    assert s["pose@0.05m,0.5deg"] == s["pose@0.5m,5deg"] == 0.0 and s["aligned"] == 0
    assert s["queries"] == 2 and s["localized"] == 0.0 and s["localization@0.05m,0.5deg"] == 0.0
    assert "rotation_error_median" not in s and "points_on_class" not in s


def test_semavoid_map_command_maps_the_courtyard_with_sift(scene_dir, tmp_path):
    from hydra import compose, initialize_config_module

    from semavoid.pipelines.map import make_map

    with initialize_config_module("semavoid.conf", version_base="1.3"):
        cfg = compose("map", [f"images={scene_dir}", "features=sift", f"output={tmp_path / 'sift'}",
                              "max_keypoints=512"])  # fmt: skip
    s = make_map(cfg)
    assert s["registered"] == 8 and s["reprojection_error"] < 1.5
    assert s["rotation_error_median"] < 3.0 and s["points_on_class"] > 0
    assert (tmp_path / "sift" / "map.png").is_file() and (tmp_path / "sift" / "reprojections.png").is_file()
    with initialize_config_module("semavoid.conf", version_base="1.3"):
        bad = compose("map", [f"images={scene_dir}", "features=sift", f"output={tmp_path / 'x'}", "+mapp=1"])
    with pytest.raises(ConfigError, match="mapp"):
        make_map(bad)


def test_supersampling_keeps_the_labels_and_converges():
    """A view rendered with 3x3 samples per pixel has the labels of its pixel centres, and it is nearer to a 9x9
    rendering (the area integral) than one bilinear sample per pixel is: the far walls no longer alias."""
    from semavoid.maps.scene import MultiViewConfig, render_multiview_scene

    small = {"views": 2, "queries": 0, "height": 72, "width": 96, "noise": 0.0}
    views = {ss: render_multiview_scene(0, MultiViewConfig(**small, supersample=ss)) for ss in (1, 3, 9)}
    assert np.mean(views[3].labels[0] == views[1].labels[0]) > 0.999
    err = {ss: np.abs(views[ss].images[0].astype(float) - views[9].images[0]).mean() for ss in (1, 3)}
    assert err[3] < 0.5 * err[1]
    with pytest.raises(ValueError, match="odd"):
        render_multiview_scene(0, MultiViewConfig(views=2, queries=0, supersample=2))
