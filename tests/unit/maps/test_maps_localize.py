"""Localisation of the held-out queries against a map: 2D-3D matches through the map's tracks, COLMAP's P3P RANSAC,
errors in the ground truth's frame."""

from __future__ import annotations

import numpy as np
import pycolmap
import pytest

from semavoid.errors import ConfigError, DataError
from semavoid.eval.matching.matchers import MutualNNMatcher
from semavoid.eval.relpose.pose_errors import rotation_error_deg
from semavoid.features import Features
from semavoid.maps.build import MapOptions, build_map
from semavoid.maps.folder import read_map_folder, write_scene
from semavoid.maps.localize import localize_queries
from tests.fixtures.maps import ProjectedPoints, tiny_scene

THRESHOLDS = [(0.25, 2.0), (0.5, 5.0)]


class Map:
    """The tiny courtyard's map with exact correspondences, and the features of its images and queries."""

    def __init__(self, root):
        scene = tiny_scene()
        self.folder = read_map_folder(write_scene(scene, root / "scene"))
        method = ProjectedPoints(scene)
        build_map(self.folder.inputs, method, MutualNNMatcher(), root / "map", MapOptions())
        self.rec = pycolmap.Reconstruction(root / "map" / "sparse" / "0")
        # the same deterministic method again: the map's features without reading the build's files
        self.features = {n: method(None, {"name": n}) for n in self.folder.inputs.names + self.folder.queries}
        self.size = (scene.images[0].shape[1], scene.images[0].shape[0])
        self.truth = self.folder.inputs.truth

    def localize(self, queries=None, **kw):
        queries = {q: self.features[q] for q in self.folder.queries} if queries is None else queries
        kw.setdefault("truth", self.truth)
        sizes = {q: self.size for q in queries}
        intrinsics = self.folder.inputs.intrinsics
        return localize_queries(self.rec, self.features, queries, sizes, MutualNNMatcher(), intrinsics,
                                thresholds=THRESHOLDS, **kw)  # fmt: skip


@pytest.fixture(scope="module")
def courtyard(tmp_path_factory):
    return Map(tmp_path_factory.mktemp("localize"))


def _random_features(n: int = 300, seed: int = 0) -> Features:
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(32, n)).astype(np.float32)
    kp = np.c_[rng.uniform(0, 191, n), rng.uniform(0, 143, n)].astype(np.float32)
    return Features(kp, np.ones(n, np.float32), d / np.linalg.norm(d, axis=0))


def test_exact_projections_localize_every_query(courtyard):
    assert len(courtyard.folder.queries) == 2 and courtyard.rec.num_reg_images() == 8
    s = courtyard.localize()
    assert s["queries"] == 2 and s["localized"] == 1.0 and s["queries_skipped"] == [] and s["aligned"] == 8
    assert s["localization@0.25m,2deg"] == s["localization@0.5m,5deg"] == 1.0
    for q, r in s["per_query"].items():
        assert r["success"] and r["map_images"] == 8 and r["inliers"] == r["correspondences"] > 100, q
        assert r["rotation_error"] < 1e-3 and r["position_error"] < 1e-3, q
        assert len(r["cam_from_world"]) == 7
    assert s["query_rotation_error_median"] < 1e-3 and s["query_position_error_median"] < 1e-3


def test_the_map_frame_pose_and_the_pixel_shift(courtyard):
    q = courtyard.folder.queries[0]
    s = courtyard.localize({q: courtyard.features[q]}, truth=None)
    assert set(s) == {"queries", "localized", "queries_skipped", "per_query"}
    qw, qx, qy, qz, *t = s["per_query"][q]["cam_from_world"]
    R = pycolmap.Rotation3d(np.array([qx, qy, qz, qw])).matrix()
    ids = {im.name: im for im in courtyard.rec.images.values()}
    R_map0 = ids["view_000.png"].cam_from_world().rotation.matrix()
    # the map is in its own frame: compare relative rotations with the truth's
    R_gt, R_gt0 = courtyard.truth[q][0], courtyard.truth["view_000.png"][0]
    assert rotation_error_deg(R @ R_map0.T, R_gt @ R_gt0.T) < 1e-3
    # keypoints already in COLMAP's convention (shifted twice) are half a pixel off: a visibly worse pose
    shifted = courtyard.features[q]
    shifted = Features(shifted.keypoints + 0.5, shifted.scores, shifted.descriptors)
    worse = courtyard.localize({q: shifted})["per_query"][q]
    assert worse["success"] and worse["rotation_error"] > 0.03


def test_a_query_with_no_true_match_is_not_localized(courtyard):
    truth = {**courtyard.truth, "random.png": courtyard.truth[courtyard.folder.queries[0]]}
    s = courtyard.localize({"random.png": _random_features()}, truth=truth)
    r = s["per_query"]["random.png"]
    assert not r["success"] and r["inliers"] < 30 and "cam_from_world" not in r and "rotation_error" not in r
    assert s["localized"] == 0.0 and s["localization@0.5m,5deg"] == 0.0 and np.isnan(s["query_rotation_error_median"])
    empty = Features(np.zeros((0, 2), np.float32), np.zeros(0, np.float32), np.zeros((32, 0), np.float32))
    r = courtyard.localize({"empty.png": empty})["per_query"]["empty.png"]
    assert not r["success"] and r["correspondences"] == 0


def test_recall_counts_each_threshold_over_all_queries(courtyard):
    q0, q1 = courtyard.folder.queries
    f0, f1 = courtyard.features[q0], courtyard.features[q1]
    (R0, t0), (R1, t1) = courtyard.truth[q0], courtyard.truth[q1]
    a = np.radians(3.0)  # a truth rotated by 3 deg about the camera centre: 3 deg off, 0 m off
    Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    c1 = -R1.T @ t1 + np.array([0.4, 0, 0])  # a truth moved by 0.4 m: 0 deg off, 0.4 m off
    truth = {**courtyard.truth, "exact": (R0, t0), "turned": (Rz @ R0, Rz @ t0), "moved": (R1, -R1 @ c1),
             "random": (R0, t0)}  # fmt: skip
    queries = {"exact": f0, "turned": f0, "moved": f1, "random": _random_features()}
    s = courtyard.localize(queries, truth=truth)
    per = s["per_query"]
    assert per["turned"]["rotation_error"] == pytest.approx(3.0, abs=1e-3) and per["turned"]["position_error"] < 1e-3
    assert per["moved"]["position_error"] == pytest.approx(0.4, abs=1e-3) and per["moved"]["rotation_error"] < 1e-3
    assert s["queries"] == 4 and s["localized"] == 0.75
    assert s["localization@0.25m,2deg"] == 0.25  # exact only
    assert s["localization@0.5m,5deg"] == 0.75  # all but the random query
    assert s["query_position_error_median"] == pytest.approx(per["exact"]["position_error"], abs=1e-3)
    two = {n: courtyard.truth[n] for n in ["view_000.png", "view_001.png", *courtyard.folder.queries]}
    s = courtyard.localize(truth=two)  # 2 map images with a truth: no frame to judge the queries in, both wrong
    assert s["localized"] == 1.0 and s["aligned"] == 2 and s["localization@0.25m,2deg"] == 0.0
    assert np.isnan(courtyard.localize(truth={})["localization@0.25m,2deg"])  # no query has a truth: not judged


def test_top_n_map_images(courtyard):
    s = courtyard.localize(top_n=2)
    for r in s["per_query"].values():
        assert r["success"] and r["map_images"] == 2 and r["rotation_error"] < 1e-3


def test_bad_inputs_are_named_or_skipped(courtyard):
    q = courtyard.folder.queries[0]
    nan = courtyard.features[q]
    nan = Features(np.where(np.arange(len(nan))[:, None] == 0, np.nan, nan.keypoints), nan.scores, nan.descriptors)
    s = courtyard.localize({"nan.png": nan, q: courtyard.features[q]})
    assert s["queries_skipped"] == ["nan.png"] and "NaN" in s["per_query"]["nan.png"]["skipped"]
    assert s["localized"] == 0.5
    assert s["localization@0.5m,5deg"] == 1.0  # nan.png has no ground truth: not judged
    other = courtyard.rec.cameras[next(iter(courtyard.rec.cameras))]
    wrong_size = pycolmap.Camera(model="PINHOLE", width=100, height=100, params=list(other.params))
    s = localize_queries(courtyard.rec, courtyard.features, {q: courtyard.features[q]}, {q: courtyard.size},
                         MutualNNMatcher(), wrong_size)  # fmt: skip
    assert s["queries_skipped"] == [q] and "camera" in s["per_query"][q]["skipped"]
    assert localize_queries(courtyard.rec, courtyard.features, {q: courtyard.features[q]}, {q: courtyard.size},
                            MutualNNMatcher())["localized"] == 1.0  # the map's camera  # fmt: skip
    permuted = dict(courtyard.features)
    f = permuted["view_003.png"]
    permuted["view_003.png"] = Features(f.keypoints[::-1].copy(), f.scores, f.descriptors[:, ::-1].copy())
    with pytest.raises(DataError, match="view_003.png"):
        localize_queries(courtyard.rec, permuted, {}, {}, MutualNNMatcher(), courtyard.folder.inputs.intrinsics)
    with pytest.raises(DataError, match="query_sizes"):
        localize_queries(courtyard.rec, courtyard.features, {q: courtyard.features[q]}, {}, MutualNNMatcher(), None)
    with pytest.raises(ConfigError, match="fx, fy, cx, cy"):
        localize_queries(courtyard.rec, courtyard.features, {}, {}, MutualNNMatcher(), [1.0, 2.0])
    with pytest.raises(ConfigError, match="max_error"):
        courtyard.localize(max_error=0)


def test_a_map_of_estimated_cameras_localizes_its_queries_with_estimated_focal_lengths(tmp_path):
    scene = tiny_scene()
    root = write_scene(scene, tmp_path / "scene")
    (root / "intrinsics.txt").unlink()  # COLMAP guesses every camera, and bundle adjustment refines each its own way
    folder = read_map_folder(root, thresholds=THRESHOLDS)
    s = build_map(folder.inputs, ProjectedPoints(scene), MutualNNMatcher(), tmp_path / "map", MapOptions())
    rec = pycolmap.Reconstruction(tmp_path / "map" / "sparse" / "0")
    assert len({tuple(c.params) for c in rec.cameras.values()}) > 1  # no one camera the queries could take
    assert s["registered"] == 8 and s["localized"] == 1.0 and s["localization@0.25m,2deg"] == 1.0
    for report in s["localization"]["per_query"].values():  # the true focal length, from COLMAP's 1.2 x 192 prior
        assert abs(report["camera"][0] - scene.K[0, 0]) < 1.0 and report["rotation_error"] < 0.1
