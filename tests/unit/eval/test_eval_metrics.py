"""Metric functions against hand-computed cases; matching, features, cache and the +SN filter on small inputs."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
import torch
from skimage import data as skdata

from semavoid.errors import ConfigError
from semavoid.eval.avoidance.benchmark import on_mask_stats
from semavoid.eval.avoidance.data import read_voc_labels, voc_colormap
from semavoid.eval.core.cache import FeatureCache
from semavoid.eval.core.registry import BENCHMARKS, get_benchmark
from semavoid.eval.core.report import comparison_table
from semavoid.eval.geometry import estimate_homography
from semavoid.eval.hpatches.metrics import corner_error, match_accuracy, reprojection_errors, warp_points
from semavoid.eval.matching.mnn import mutual_nn_match
from semavoid.features import GroundTruthMasker, PlainExtractor, SemanticFilter, build_features

H = np.array([[1.05, 0.02, 5.0], [-0.01, 0.98, -3.0], [1e-4, -5e-5, 1.0]])


def test_perfect_matches_give_mma_and_mha_of_one():
    rng = np.random.default_rng(0)
    kp0 = rng.uniform(0, 300, (200, 2))
    kp1 = warp_points(kp0, H)
    acc = match_accuracy(reprojection_errors(kp0, kp1, H), [1, 3, 5])
    assert acc == {1.0: 1.0, 3.0: 1.0, 5.0: 1.0}
    H_est = estimate_homography(kp0, kp1, threshold=3.0, confidence=0.9999, max_iters=10000)
    assert corner_error(H_est, H, 320, 240) < 1e-3  # MHA@1 = 1 for this pair


def test_known_outlier_fraction_gives_known_mma():
    rng = np.random.default_rng(1)
    kp0 = rng.uniform(0, 300, (100, 2))
    kp1 = warp_points(kp0, H)
    kp1[:30] += np.array([10.0, 0.0])  # 30 % outliers, 10 px off; the other 70 % exact
    kp1[30:40] += np.array([0.0, 2.0])  # 10 % 2 px off: correct at 3 and 5 px, wrong at 1 px
    acc = match_accuracy(reprojection_errors(kp0, kp1, H), [1, 3, 5, 20])
    assert acc == pytest.approx({1.0: 0.6, 3.0: 0.7, 5.0: 0.7, 20.0: 1.0})
    # MAGSAC ignores the outliers: the homography is still right
    H_est = estimate_homography(kp0, kp1, threshold=1.0, confidence=0.9999, max_iters=10000)
    assert corner_error(H_est, H, 320, 240) < 0.5


def test_pair_without_matches_is_an_infinite_error():
    assert match_accuracy(np.zeros(0), [1, 3]) == {1.0: 0.0, 3.0: 0.0}
    assert estimate_homography(np.zeros((3, 2)), np.zeros((3, 2)), threshold=3, confidence=0.99, max_iters=10) is None
    assert corner_error(None, H, 10, 10) == float("inf")


def test_corner_error_is_the_mean_corner_distance():
    shift = np.array([[1.0, 0, 3.0], [0, 1.0, 4.0], [0, 0, 1.0]])  # every corner moves by 5 px
    assert corner_error(shift, np.eye(3), 100, 50) == pytest.approx(5.0)
    # x2 zoom about (0,0): corner (W-1,0) moves W-1 px, (0,H-1) moves H-1, (W-1,H-1) moves their hypotenuse
    zoom = np.diag([2.0, 2.0, 1.0])
    assert corner_error(zoom, np.eye(3), 101, 51) == pytest.approx((100 + 50 + np.hypot(100, 50)) / 4)


def test_mutual_nearest_neighbours_are_exact_and_cross_checked():
    rng = np.random.default_rng(2)
    d0 = rng.normal(size=(16, 30)).astype(np.float32)
    perm = rng.permutation(30)
    d1 = np.concatenate([d0[:, perm], rng.normal(size=(16, 5)).astype(np.float32) * 10], 1)
    m = mutual_nn_match(d0, d1)
    assert len(m) == 30 and (perm[m[:, 1]] == m[:, 0]).all()
    # two queries sharing one nearest neighbour: only the mutual one survives
    a = np.array([[0.0, 0.1]], np.float32)
    assert mutual_nn_match(a, np.array([[0.0]], np.float32)).tolist() == [[0, 0]]
    with pytest.raises(ConfigError, match="no descriptor"):
        mutual_nn_match(np.zeros((0, 3)), np.zeros((0, 3)))


def test_the_ratio_test_drops_ambiguous_pairs_in_both_directions(monkeypatch):
    import semavoid.eval.matching.mnn as matching

    rng = np.random.default_rng(3)
    d0 = rng.normal(size=(8, 500)).astype(np.float32)
    # every other keypoint of image 1 has a near twin, as neighbouring pixels of a dense detector have
    copies = d0 + rng.normal(size=d0.shape).astype(np.float32) * 0.01
    d1 = np.concatenate([copies, copies[:, ::2] + rng.normal(size=(8, 250)).astype(np.float32) * 1e-4], 1)
    plain, ratio = mutual_nn_match(d0, d1), mutual_nn_match(d0, d1, ratio=0.8)
    assert len(plain) == 500 and (plain[:, 0] == np.arange(500)).all()
    # the twinned half is ambiguous: gone; the other half is kept
    assert set(ratio[:, 0].tolist()) == set(range(1, 500, 2))
    assert mutual_nn_match(d0, d1, ratio=1.0).tolist() == plain.tolist()
    swapped = mutual_nn_match(d1, d0, ratio=0.8)[:, ::-1]
    assert sorted(map(tuple, swapped.tolist())) == sorted(map(tuple, ratio.tolist()))
    # the second-nearest of image 1's keypoints must be kept across row blocks
    monkeypatch.setattr(matching, "_BLOCK", 64)
    assert mutual_nn_match(d0, d1, ratio=0.8).tolist() == ratio.tolist()
    assert mutual_nn_match(d1, d0, ratio=0.8)[:, ::-1].tolist() == swapped.tolist()
    with pytest.raises(ConfigError, match="ratio"):
        mutual_nn_match(d0, d1, ratio=1.5)


def test_on_mask_stats_rounds_to_the_nearest_pixel():
    mask = np.zeros((4, 4), bool)
    mask[1, 2] = True
    frac, count = on_mask_stats(np.array([[2.2, 0.9], [0.0, 0.0], [3.0, 3.0], [1.6, 1.4]]), mask)
    assert (frac, count) == (0.5, 2)
    assert np.isnan(on_mask_stats(np.zeros((0, 2)), mask)[0])


def test_voc_palette_colours_map_back_to_class_indices(tmp_path):
    import cv2

    labels = np.array([[0, 15, 15], [255, 12, 0]], np.uint8)
    cv2.imwrite(str(tmp_path / "c.png"), cv2.cvtColor(voc_colormap()[labels], cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(tmp_path / "i.png"), labels)
    assert (read_voc_labels(tmp_path / "c.png") == labels).all()
    assert (read_voc_labels(tmp_path / "i.png") == labels).all()
    assert tuple(voc_colormap()[15]) == (192, 128, 128)  # VOC's person colour


def test_opencv_methods_are_sorted_and_honour_the_exclusion_mask():
    image = skdata.astronaut()
    exclude = np.zeros(image.shape[:2], bool)
    exclude[:, :256] = True
    for name, dim in (("sift", 128), ("orb", 32)):
        method = build_features({"name": name, "max_keypoints": 300})
        f = method.extract(image)
        assert len(f) == 300 and f.descriptors.shape == (dim, 300)
        assert (np.diff(f.scores) <= 0).all()
        g = method.extract(image, exclude)
        assert len(g) > 0 and np.rint(g.keypoints[:, 0]).min() >= 256


def test_sn_filter_keeps_the_budget_off_the_mask():
    image = skdata.astronaut()
    mask = np.zeros(image.shape[:2], bool)
    mask[100:400, 100:400] = True
    method = build_features(
        {"name": "detector", "detector": {"name": "tiny_cnn", "weights": "demo-teacher"}, "max_keypoints": 500}
    )
    plain = PlainExtractor(method)(image, {"name": "a"})
    sn = SemanticFilter(method, GroundTruthMasker(), mode="refill")(image, {"name": "a", "mask": mask})
    assert on_mask_stats(plain.keypoints, mask)[0] > 0.2
    assert len(sn) == 500 and on_mask_stats(sn.keypoints, mask)[1] == 0
    with pytest.raises(ConfigError, match="needs a benchmark with class masks"):
        SemanticFilter(method, GroundTruthMasker())(image, {"name": "a"})


def test_unknown_feature_options_and_names_fail_loudly():
    with pytest.raises(ConfigError, match=r"unknown option\(s\) \['max_keypoint'\]"):
        build_features({"name": "sift", "max_keypoint": 10})
    with pytest.raises(ConfigError, match="registered feature methods: .*sift"):
        build_features({"name": "surf"})
    with pytest.raises(ConfigError, match="unknown descriptor"):
        build_features({"name": "detector", "detector": {"name": "classical"}, "descriptor": {"name": "hardnet"}})
    with pytest.raises(ConfigError, match="registered benchmarks: avoidance, hpatches, privacy, relpose"):
        get_benchmark("megadepth")


def test_cache_reuses_features_and_refuses_other_settings(tmp_path):
    image = skdata.camera()[:128, :128, None].repeat(3, 2)
    calls = []
    ex = PlainExtractor(build_features({"name": "sift", "max_keypoints": 50}))
    path = tmp_path / "features.h5"
    with FeatureCache(path, ex) as cache:
        f = cache.get("seq/1.ppm", lambda: calls.append(1) or image)
    with FeatureCache(path, ex) as cache:
        g = cache.get("seq/1.ppm", lambda: calls.append(1) or image)
        assert cache.reused == 1 and cache.image_size("seq/1.ppm") == (128, 128)
    assert len(calls) == 1 and np.array_equal(f.keypoints, g.keypoints)
    with h5py.File(path) as h5:  # hloc layout
        grp = h5["seq"]["1.ppm"]
        assert grp["keypoints"].shape == (len(f), 2) and grp["descriptors"].shape == (128, len(f))
        assert json.loads(h5.attrs["semavoid_identity"])["max_keypoints"] == 50
        with h5py.File(tmp_path / "partial.h5", "w") as bad:  # a group left half-written by a killed run
            bad.create_group("seq/1.ppm").create_dataset("keypoints", data=np.zeros((1, 2)))
            bad.attrs["semavoid_identity"] = h5.attrs["semavoid_identity"]
    with FeatureCache(tmp_path / "partial.h5", ex) as cache:
        assert len(cache.get("seq/1.ppm", lambda: image)) == len(f) and cache.extracted == 1
    other = PlainExtractor(build_features({"name": "sift", "max_keypoints": 60}))
    with pytest.raises(ConfigError, match="other settings"), FeatureCache(path, other) as cache:
        cache.get("seq/1.ppm", lambda: image)
    with FeatureCache(path, other, mode="overwrite") as cache:
        assert len(cache.get("seq/1.ppm", lambda: image)) <= 60 and cache.extracted == 1


def test_cache_re_extracts_when_the_source_or_the_sn_mask_changes(tmp_path):
    image = skdata.camera()[:64, :64, None].repeat(3, 2)
    method = build_features({"name": "sift", "max_keypoints": 30})
    with FeatureCache(tmp_path / "a.h5", PlainExtractor(method)) as cache:
        cache.get("x.png", lambda: image, {"source": "seed0"})
        cache.get("x.png", lambda: image, {"source": "seed0"})
        cache.get("x.png", lambda: image, {"source": "seed1"})  # another image under the same name
        assert (cache.extracted, cache.reused) == (2, 1)
    mask = np.zeros((64, 64), bool)
    sn = SemanticFilter(method, GroundTruthMasker())
    with FeatureCache(tmp_path / "b.h5", sn) as cache:
        cache.get("x.png", lambda: image, {"mask": mask})
        cache.get("x.png", lambda: image, {"mask": mask})
        mask2 = mask.copy()
        mask2[:32] = True  # another class avoided: the +SN features differ
        cache.get("x.png", lambda: image, {"mask": mask2})
        assert (cache.extracted, cache.reused) == (2, 1)


def test_comparison_table_bolds_the_best_per_column():
    bench = BENCHMARKS["avoidance"] if "avoidance" in BENCHMARKS else get_benchmark("avoidance")
    table = comparison_table(bench, {"A": {"on_mask@10": 0.2}, "B": {"on_mask@10": 0.05}})
    assert "| B | **5.00** |" in table and "| A | 20.00 |" in table  # lower is better for avoidance
    hp = get_benchmark("hpatches")
    table = comparison_table(hp, {"A": {"mma@3": 0.9, "mma@3/i": 0.1}, "B": {"mma@3": 0.8}})
    assert "| A | **90.00** |" in table and "mma@3/i" not in table


@pytest.mark.slow
def test_dedode_descriptor_loads_the_official_key_layout(tmp_path):

    from semavoid.features.descriptors import _DeDoDeNet

    net = _DeDoDeNet("B").net  # random weights, saved as the official dedode_descriptor_B.pth is laid out
    torch.save(net.state_dict(), tmp_path / "dedode_descriptor_B.pth")
    spec = {
        "name": "detector",
        "detector": {"name": "tiny_cnn", "weights": "demo-teacher"},
        "descriptor": {"name": "dedode", "weights": str(tmp_path / "dedode_descriptor_B.pth"), "kind": "B"},
        "max_keypoints": 40,
    }
    f = build_features(spec).extract(skdata.astronaut()[:60, :70])  # 60x70: not a multiple of 8, padded inside
    assert f.descriptors.shape == (256, 40)
    assert np.allclose(np.linalg.norm(f.descriptors, axis=0), 1, atol=1e-4)

    # the sampling position: a network whose "descriptor" is its pixel position (x + 1, y + 1)
    class Ramp(torch.nn.Module):
        def forward(self, x):
            h, w = x.shape[-2:]
            yy, xx = torch.meshgrid(
                torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32), indexing="ij"
            )
            return torch.stack([xx + 1, yy + 1])[None]

    from semavoid.features.descriptors import DeDoDeDescriptor

    desc = DeDoDeDescriptor(str(tmp_path / "dedode_descriptor_B.pth"), kind="B")
    desc.model.net = Ramp()
    kp = np.array([[3.0, 7.0], [20.0, 5.0], [0.0, 0.0]], np.float32)
    d, kept = desc.describe(skdata.astronaut()[:30, :40], kp)
    assert kept.all() and np.allclose(d[0] / d[1], (kp[:, 0] + 1) / (kp[:, 1] + 1), atol=1e-5)
    with pytest.raises(ConfigError, match="kind must be 'B' or 'G'"):
        build_features({**spec, "descriptor": {"name": "dedode", "weights": str(tmp_path / "x.pth")}})
