"""COLMAP's side of a map: the mapper's options, several attempts, GLOMAP, and images of several sizes."""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pycolmap
import pytest

from semavoid.errors import ConfigError, DataError
from semavoid.eval.matching.matchers import MutualNNMatcher
from semavoid.features import Features
from semavoid.maps import colmap
from semavoid.maps.build import MapOptions, build_map
from semavoid.maps.folder import read_map_folder
from tests.fixtures.maps import TINY_THRESHOLDS, ProjectedPoints, map_tiny

THRESHOLDS = TINY_THRESHOLDS


def test_mapper_options_reach_colmap_and_a_typo_fails_before_mapping(scene, scene_dir, tmp_path):
    given = {"mapper": {"init_min_tri_angle": 24, "image_selection_method": "MAX_VISIBLE_POINTS_NUM"}}
    opts = colmap.pipeline_options("incremental", given | {"min_model_size": 5})
    assert opts.mapper.init_min_tri_angle == 24 and opts.min_model_size == 5
    assert opts.mapper.image_selection_method.name == "MAX_VISIBLE_POINTS_NUM"
    assert opts.mapper.init_min_num_inliers == pycolmap.IncrementalPipelineOptions().mapper.init_min_num_inliers
    with pytest.raises(ConfigError, match=r"mapper_options\.mapper\.init_min_tri_angl .*init_min_tri_angle"):
        MapOptions(mapper_options={"mapper": {"init_min_tri_angl": 24}})
    with pytest.raises(ConfigError, match="random_seed"):
        MapOptions(mapper_options={"random_seed": 3})
    with pytest.raises(ConfigError, match="min_model_size"):
        MapOptions(mapper_options={"min_model_size": "many"})
    with pytest.raises(ConfigError, match="MIN_UNCERTAINTY"):
        MapOptions(mapper_options={"mapper": {"image_selection_method": "BEST"}})
    with pytest.raises(ConfigError, match="group of options"):
        MapOptions(mapper_options={"mapper": 3})
    # in a real mapping: the pairs hold about 400 matches, and COLMAP maps no pair with fewer than min_num_matches
    s = map_tiny(scene, scene_dir, tmp_path / "small", queries=False, mapper_options={"min_num_matches": 10**5})
    assert s["registered"] == 0 and "COLMAP reconstructed nothing" in s["failure"]
    assert s["mapper"] == {"name": "incremental", "options": {"min_num_matches": 10**5}}
    assert map_tiny(scene, scene_dir, tmp_path / "default", queries=False)["registered"] == 8


def test_images_of_two_sizes_map_with_a_camera_each_and_their_pictures(scene, scene_dir, tmp_path):
    root = tmp_path / "sizes"
    shutil.copytree(scene_dir, root)
    (root / "intrinsics.txt").unlink()  # COLMAP's guess from each size, refined by bundle adjustment
    big = [n for n in scene.names if not n.startswith("query")][::2]
    for name in big:  # every other view 1.5x larger, its mask too
        for sub, interp in (("images", cv2.INTER_LINEAR), ("masks", cv2.INTER_NEAREST)):
            f = root / sub / name
            cv2.imwrite(str(f), cv2.resize(cv2.imread(str(f), cv2.IMREAD_UNCHANGED), (288, 216), interpolation=interp))

    class Scaled(ProjectedPoints):  # the exact projections, in the pixels of the larger views where they are
        def __call__(self, image, record):
            f = super().__call__(image, record)
            s = image.shape[1] / scene.images[self.index[record["name"]]].shape[1]
            return Features(((f.keypoints + 0.5) * s - 0.5).astype(np.float32), f.scores, f.descriptors)

    folder = read_map_folder(root, thresholds=THRESHOLDS)
    folder.inputs.queries = []
    s = build_map(folder.inputs, Scaled(scene), MutualNNMatcher(), tmp_path / "map", MapOptions())
    assert s["registered"] == 8 and s["reprojection_error"] < 0.05 and s["rotation_error_median"] < 0.1
    rec = pycolmap.Reconstruction(tmp_path / "map" / "sparse" / "0")
    sizes = {(c.width, c.height) for c in rec.cameras.values()}
    assert sizes == {(192, 144), (288, 216)}
    focal = {(c.width, c.height): c.params[0] for c in rec.cameras.values()}  # refined to the true focal lengths
    assert abs(focal[(288, 216)] - 1.5 * scene.K[0, 0]) < 1.0 and abs(focal[(192, 144)] - scene.K[0, 0]) < 1.0
    picture = cv2.imread(str(tmp_path / "map" / "reprojections.png"))
    assert picture is not None and picture.shape[0] > 2 * 216  # two rows of tiles, each as large as the largest
    with pytest.raises(
        ConfigError, match=r"camera_mode=single .* 2 sizes \(view_000.png: 288x216, view_001.png: 192x144"
    ):
        build_map(
            folder.inputs, Scaled(scene), MutualNNMatcher(), tmp_path / "single", MapOptions(camera_mode="single")
        )
    folder.inputs.intrinsics = [1.0, 1.0, 1.0, 1.0]
    with pytest.raises(DataError, match="intrinsics.txt gives one camera, but the images come in 2 sizes"):
        build_map(folder.inputs, Scaled(scene), MutualNNMatcher(), tmp_path / "known", MapOptions())


def _thinned(rec, drop: int):
    """``rec`` less ``drop`` of its 3D points: the same images registered, fewer points."""
    for pid in list(rec.points3D)[:drop]:
        rec.delete_point3D(pid)
    return rec


def test_attempts_keep_the_largest_mapping(scene, scene_dir, tmp_path, monkeypatch):
    real, seeds = colmap.run_mapper, []

    def attempts(*args, seed, **kw):  # a map with fewer points, the full one, then a bad initial pair: nothing
        seeds.append(seed)
        k = len(seeds) - 1
        return None if k == 2 else _thinned(real(*args, seed=seed, **kw), 50 if k == 0 else 0)

    monkeypatch.setattr(colmap, "run_mapper", attempts)
    s = map_tiny(scene, scene_dir, tmp_path / "a", queries=False, attempts=3, seed=7)
    assert seeds == [7, 1007, 2007] and s["seed"] == 7 and s["registered"] == 8
    full = s["attempts"][1]["points3D"]
    assert [(a["registered"], a["points3D"]) for a in s["attempts"]] == [(8, full - 50), (8, full), (0, 0)]
    assert s["points3D"] == full == pycolmap.Reconstruction(tmp_path / "a" / "sparse" / "0").num_points3D()
    with pytest.raises(ConfigError, match="attempts must be >= 1"):
        MapOptions(attempts=0)


def test_of_colmaps_models_the_map_is_the_one_with_most_images_then_points(scene, scene_dir, tmp_path, monkeypatch):
    real = pycolmap.incremental_mapping
    made = {}

    def two_models(database, image_dir, out, opts):  # COLMAP's models: a thinned copy first, then the full one
        full = real(database, image_dir, out, opts)[0]
        made["full"] = full.num_points3D()
        return {0: _thinned(pycolmap.Reconstruction(full), 30), 1: full}

    monkeypatch.setattr(pycolmap, "incremental_mapping", two_models)
    s = map_tiny(scene, scene_dir, tmp_path / "m", queries=False)
    assert s["registered"] == 8 and s["points3D"] == made["full"]


def test_mapper_options_refuse_the_seeds_at_any_depth_and_take_enum_members():
    for owned in ({"num_threads": 2}, {"mapper": {"random_seed": 5}}, {"triangulation": {"random_seed": 1}}):
        with pytest.raises(ConfigError, match="cannot be set: map.seed"):
            colmap.pipeline_options("incremental", owned)
    member = pycolmap.IncrementalPipelineOptions().mapper.image_selection_method  # a todict() round trip
    opts = colmap.pipeline_options("incremental", {"mapper": {"image_selection_method": member}})
    assert opts.mapper.image_selection_method == member


def test_global_mapper_maps_the_courtyard(scene, scene_dir, tmp_path):
    s = map_tiny(scene, scene_dir, tmp_path / "global", queries=False, mapper="global")
    assert s["registered"] == 8 and s["rotation_error_median"] < 1e-2
    known = [float(v) for v in (scene_dir / "intrinsics.txt").read_text().split()]
    for camera in pycolmap.Reconstruction(tmp_path / "global" / "sparse" / "0").cameras.values():
        assert list(camera.params) == known  # kept fixed by GLOMAP's bundle adjustment too


def test_one_camera_for_several_sizes_is_refused_where_colmap_would_share_it():
    from semavoid.maps.build import _check_one_camera

    sizes = {"a/1.png": (192, 144), "a/2.png": (192, 144), "b/3.png": (288, 216), "q.png": (100, 100)}
    mapped = ["a/1.png", "a/2.png", "b/3.png"]
    _check_one_camera(sizes, mapped, None, "per_folder")  # one size per folder
    _check_one_camera(sizes, mapped[:2], None, "single")  # the query's size does not enter the database
    with pytest.raises(ConfigError, match=r"single gives every image one camera, but they come in 2 sizes"):
        _check_one_camera(sizes, mapped, None, "single")
    mixed = sizes | {"a/2.png": (288, 216)}
    with pytest.raises(ConfigError, match=r"per_folder gives every image of a/ one camera"):
        _check_one_camera(mixed, mapped, None, "per_folder")
    with pytest.raises(DataError, match="intrinsics.txt gives one camera, but the images come in 2 sizes"):
        _check_one_camera({"x.png": (192, 144), "q.png": (100, 100)}, ["x.png"], [1.0] * 4, "auto")  # queries too


def test_an_estimated_query_camera_outside_colmaps_bounds_is_bogus():
    from semavoid.maps.query_camera import bogus_camera, query_camera

    guess = query_camera(None, (192, 144))
    assert guess.model.name == "SIMPLE_RADIAL" and list(guess.params) == [1.2 * 192, 96.0, 72.0, 0.0]
    assert not bogus_camera(guess)
    guess.params = [50 * 192, 96.0, 72.0, 0.0]
    assert bogus_camera(guess)
