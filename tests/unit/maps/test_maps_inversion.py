"""Map inversion (InvSfM's threat model): a view's sparse input from a map, the points' descriptors, the attack."""

from __future__ import annotations

import math

import numpy as np
import pycolmap
import pytest

from semavoid.errors import ConfigError, DataError
from semavoid.eval.matching.matchers import MutualNNMatcher
from semavoid.features import Features
from semavoid.maps.build import MapOptions, build_map
from semavoid.maps.folder import read_map_folder, write_scene
from semavoid.maps.inversion import (
    invert_map,
    map_sparse_input,
    map_view_features,
    point_descriptors,
    read_map,
)
from tests.fixtures.maps import ProjectedPoints, tiny_scene

W, H, F, CX, CY = 16, 12, 10.0, 8.0, 6.0  # a PINHOLE camera in COLMAP's convention


def _xyz(x: float, y: float, depth: float = 1.0) -> np.ndarray:
    """The 3D point (camera 1's frame = world) that projects onto semavoid's pixel ``(x, y)``."""
    u, v = x + 0.5, y + 0.5  # COLMAP's coordinates
    return np.array([(u - CX) / F * depth, (v - CY) / F * depth, depth])


@pytest.fixture
def hand_map():
    """Two views; point 1 seen by both, point 2 by view 1 only, point 3 by view 2 only (but inside view 1)."""
    rec = pycolmap.Reconstruction()
    rec.add_camera_with_trivial_rig(pycolmap.Camera(model="PINHOLE", width=W, height=H, params=[F, F, CX, CY],
                                                    camera_id=1))  # fmt: skip
    world = {1: _xyz(3, 2), 2: _xyz(10, 7, 2.0), 3: _xyz(5, 9)}
    poses = {1: pycolmap.Rigid3d(), 2: pycolmap.Rigid3d(pycolmap.Rotation3d(), [0.1, 0.0, 0.0])}
    seen = {1: [1, 2], 2: [1, 3]}
    for i, pose in poses.items():
        xy = [pose * world[p] for p in seen[i]]
        kp = np.array([[F * x / z + CX, F * y / z + CY] for x, y, z in xy])
        rec.add_image_with_trivial_frame(pycolmap.Image(name=f"{i}.png", keypoints=kp, camera_id=1, image_id=i), pose)
    for p, xyz in world.items():
        track = pycolmap.Track()
        for i in (1, 2):
            if p in seen[i]:
                track.add_element(i, seen[i].index(p))
        assert rec.add_point3D(xyz, track) == p  # ids count from 1
    d = {1: np.array([[1, 0], [0, 0], [0, 2], [0, 0]], np.float32),  # (D=4, N=2) of view 1: point 1, point 2
         2: np.array([[3, 0], [0, 0], [0, 0], [0, 1]], np.float32)}  # view 2: point 1, point 3  # fmt: skip
    feats = {f"{i}.png": Features(np.zeros((2, 2), np.float32), np.ones(2, np.float32), d[i]) for i in (1, 2)}
    return rec, feats


def test_mean_descriptors_are_normalised_track_means(hand_map):
    rec, feats = hand_map
    mean = point_descriptors(rec, feats)
    assert np.allclose(mean[1], [1, 0, 0, 0])  # mean of (1,0,0,0) and (3,0,0,0), normalised
    assert np.allclose(mean[2], [0, 0, 1, 0]) and np.allclose(mean[3], [0, 0, 0, 1])
    feats["2.png"].descriptors[:, 0] = [0, 1, 0, 0]
    assert np.allclose(point_descriptors(rec, feats)[1], np.array([1, 1, 0, 0]) / math.sqrt(2))
    own = point_descriptors(rec, feats, "observation", "2.png")
    assert np.allclose(own[1], [0, 1, 0, 0])  # view 2's own observation
    assert np.allclose(own[2], [0, 0, 1, 0])  # view 2 does not observe point 2: the mean
    with pytest.raises(ConfigError, match="image_name"):
        point_descriptors(rec, feats, "observation")
    with pytest.raises(ConfigError, match="mean"):
        point_descriptors(rec, feats, "median")


def test_sparse_input_puts_each_descriptor_at_its_projected_pixel(hand_map):
    rec, feats = hand_map
    desc = {1: np.array([1, 2, 3, 4], np.float32), 2: np.array([5, 6, 7, 8], np.float32), 3: np.ones(4, np.float32)}
    x = map_sparse_input(rec, "1.png", desc, (H, W))
    expected = np.zeros((5, H, W), np.float32)
    expected[:4, 2, 3], expected[:4, 7, 10] = desc[1], desc[2]  # point 3 is not observed by view 1
    expected[4, 2, 3] = expected[4, 7, 10] = 1  # occupancy
    assert x.shape == (5, H, W) and np.array_equal(x.numpy(), expected)
    every = map_sparse_input(rec, "1.png", desc, (H, W), visibility="in_view")
    assert every[4].sum() == 3 and np.array_equal(every[:4, 9, 5].numpy(), desc[3])
    f = map_view_features(rec, "1.png", desc, (H, W))
    assert np.allclose(f.keypoints, [[3, 2], [10, 7]], atol=1e-5) and f.scores.tolist() == [2, 1]  # track lengths
    assert len(map_view_features(rec, "1.png", desc, (H, W), max_points=1)) == 1
    # at twice the size the camera scales about COLMAP's corner origin: semavoid's x -> 2x + 0.5
    assert np.allclose(map_view_features(rec, "1.png", desc, (2 * H, 2 * W)).keypoints, [[6.5, 4.5], [20.5, 14.5]])
    with pytest.raises(DataError, match="not a registered image"):
        map_sparse_input(rec, "9.png", desc, (H, W))


@pytest.fixture(scope="module")
def tiny_maps(tmp_path_factory):
    """Maps of two courtyards (seeds 0 and 1) by exact projections of known points."""
    maps = {}
    for seed in (0, 1):
        scene = tiny_scene(seed)
        root = write_scene(scene, tmp_path_factory.mktemp(f"courtyard{seed}"))
        out = tmp_path_factory.mktemp(f"map{seed}")
        build_map(read_map_folder(root).inputs, ProjectedPoints(scene, 200, seed), MutualNNMatcher(), out,
                  MapOptions())  # fmt: skip
        maps[seed] = read_map(out, root)
    return maps


def test_projected_points_land_on_their_observations(tiny_maps):
    m = tiny_maps[0]
    name = sorted(m.images)[0]
    image = m.rec.find_image_with_name(name)
    desc = point_descriptors(m.rec, m.features)
    f = map_view_features(m.rec, name, desc, m.images[name].shape[:2])
    observed = {p.point3D_id: i for i, p in enumerate(image.points2D) if p.has_point3D()}
    assert len(f) == len(observed) > 20
    kp = m.features[name].keypoints  # semavoid's pixels of the exact feature method
    by_point = {pid: kp[i] for pid, i in observed.items()}
    nearest = [min(np.abs(by_point[pid] - xy).max() for pid in observed) for xy in f.keypoints]
    assert max(nearest) < 1e-2  # an offset applied the wrong way would be 0.5 px off


def test_invert_map_trains_on_another_scene_and_reports_in_and_out(tiny_maps):
    r = invert_map(tiny_maps[0], [tiny_maps[1]], size=(48, 64), steps=3, batch_size=2, base_channels=4)
    assert r["views"] == len(tiny_maps[0].images) and r["attack_views"] == len(tiny_maps[1].images)
    for key in ("mae_in", "mae_out", "error_ratio", "psnr_in", "ssim_out"):
        assert math.isfinite(r[key]), key
    assert r["points"] > 0 and 0 <= r["points_in_mask"] <= 1 and len(r["per_view"]) == r["views"]
    with pytest.raises(DataError, match="other scenes"):
        invert_map(tiny_maps[0], [tiny_maps[0]], size=(48, 64), steps=1)
    with pytest.raises(ConfigError, match="multiple of 8"):
        invert_map(tiny_maps[0], [tiny_maps[1]], size=(44, 64), steps=1)


def test_invert_maps_audits_every_group_with_one_attacker(tiny_maps, monkeypatch):
    from semavoid.maps import inversion

    trained = []
    real = inversion.train_attack
    monkeypatch.setattr(inversion, "train_attack", lambda *a, **k: trained.append(1) or real(*a, **k))
    kw = dict(size=(48, 64), steps=3, batch_size=2, base_channels=4)
    groups = inversion.invert_maps({"one": tiny_maps[0], "twice": [tiny_maps[0], tiny_maps[0]]}, [tiny_maps[1]], **kw)
    assert len(trained) == 1
    one, twice = groups["one"], groups["twice"]
    assert twice["views"] == 2 * one["views"] and {r["map"] for r in twice["per_view"]} == {0, 1}
    # one attacker for every group: the same map gives the same reconstruction in both, and the same as invert_map's
    assert twice["mae_in"] == pytest.approx(one["mae_in"]) and twice["error_ratio"] == pytest.approx(one["error_ratio"])
    assert invert_map(tiny_maps[0], [tiny_maps[1]], **kw)["mae_in"] == pytest.approx(one["mae_in"])


def test_colour_appends_the_points_rgb(hand_map):
    from semavoid.maps.inversion import with_colour

    rec, feats = hand_map
    rec.points3D[1].color = np.array([255, 0, 51], np.uint8)
    out = with_colour(rec, point_descriptors(rec, feats))
    assert out[1].shape == (7,) and out[1].dtype == np.float32
    np.testing.assert_allclose(out[1][4:], [1.0, 0.0, 0.2], atol=1e-6)
    np.testing.assert_allclose(out[1][:4], point_descriptors(rec, feats)[1])


def test_the_person_probe_runs_on_the_reconstructions_and_on_the_originals(tiny_maps):
    """A detector that finds every person in the originals (their mask boxes) and none in anything else."""
    import cv2

    from semavoid.maps.inversion import InversionOptions, audit_maps, train_map_attacker
    from semavoid.privacy.probes import mask_boxes

    opts = InversionOptions(size=[48, 64], steps=2, batch_size=2, base_channels=4)
    audited = tiny_maps[0]
    truth = {}
    for name, image in audited.images.items():
        small = cv2.resize(image, (64, 48), interpolation=cv2.INTER_AREA)
        mask = cv2.resize(audited.masks[name].astype(np.uint8), (64, 48), interpolation=cv2.INTER_NEAREST)
        truth[small.tobytes()] = mask_boxes(mask.astype(bool))
    assert sum(len(b) for b in truth.values()) > 0
    oracle = lambda image: truth.get(np.ascontiguousarray(image).tobytes(), np.zeros((0, 4)))  # noqa: E731
    r = audit_maps(train_map_attacker([tiny_maps[1]], opts), {"map": audited}, oracle)["map"]
    assert r["yolo_recall_original"] == 1.0 and r["yolo_precision_original"] == 1.0
    assert r["yolo_recall"] == 0.0 and math.isnan(r["yolo_precision"])  # nothing found in the reconstructions
    assert "yolo_recall" not in audit_maps(train_map_attacker([tiny_maps[1]], opts), {"map": audited})["map"]
