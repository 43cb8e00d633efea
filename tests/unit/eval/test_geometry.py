"""The robust estimators (``benchmark.estimator: opencv | poselib | pycolmap``): each recovers a synthetic two-view
pose and homography from noisy matches with outliers; a wrong or uninstalled estimator fails before any work."""

from __future__ import annotations

import json
import math
import sys

import cv2
import numpy as np
import pytest

from semavoid.errors import ConfigError, MissingResourceError
from semavoid.eval.core.cache import FeatureCache
from semavoid.eval.geometry import Estimator, estimate_homography, estimate_relative_pose
from semavoid.eval.hpatches.benchmark import HPatchesConfig
from semavoid.eval.hpatches.metrics import corner_error
from semavoid.eval.relpose.benchmark import RelPoseConfig, run_relpose
from semavoid.eval.relpose.pose_errors import rotation_error_deg, translation_error_deg
from semavoid.pipelines.evaluate import evaluate
from tests.conftest import compose_eval
from tests.fixtures.eval import write_hpatches
from tests.unit.eval.test_relpose import StubExtractor, pairs_line, relative, scene, write_image

ESTIMATORS = [e.value for e in Estimator]
# two different cameras, principal points off the image centre, so each camera's K and pixel convention count
K0 = np.array([[500.0, 0, 310], [0, 520, 250], [0, 0, 1]])
K1 = np.array([[620.0, 0, 330], [0, 600, 230], [0, 0, 1]])
R_GT = cv2.Rodrigues(np.array([0.04, -0.15, 0.03]))[0]
T_GT = np.array([1.0, 0.1, 0.2])


def _project(X: np.ndarray, K: np.ndarray) -> np.ndarray:
    x = X @ K.T
    return x[:, :2] / x[:, 2:]


def two_views(noise: float = 0.0, outliers: float = 0.0, n: int = 300, seed: int = 0):
    """Matched ``(n,2)`` pixels of points seen by camera 0 and by camera 1 (``x1 = R_GT x0 + T_GT``); a fraction
    ``outliers`` of image 1's moved anywhere in the image. Returns ``kp0, kp1, outlier mask``."""
    rng = np.random.default_rng(seed)
    X = rng.uniform([-2, -1.5, 4], [2, 1.5, 8], (n, 3))
    kp0 = _project(X, K0) + rng.normal(0, noise, (n, 2))
    kp1 = _project(X @ R_GT.T + T_GT, K1) + rng.normal(0, noise, (n, 2))
    out = rng.random(n) < outliers
    kp1[out] = rng.uniform([0, 0], [640, 480], (int(out.sum()), 2))
    return kp0, kp1, out


@pytest.mark.parametrize("estimator", ESTIMATORS)
def test_each_estimator_recovers_the_relative_pose(estimator):
    kp0, kp1, _ = two_views()
    R, t, inliers = estimate_relative_pose(kp0, kp1, K0, K1, estimator=estimator)
    assert rotation_error_deg(R, R_GT) < 1e-3 and translation_error_deg(t, T_GT) < 1e-3 and inliers.all()
    kp0, kp1, out = two_views(noise=0.5, outliers=0.25, seed=1)
    R, t, inliers = estimate_relative_pose(kp0, kp1, K0, K1, 1.0, 0.99999, 10000, estimator)
    assert rotation_error_deg(R, R_GT) < 1.0 and translation_error_deg(t, T_GT) < 3.0  # OpenCV: no refinement
    assert float(t @ T_GT) > 0 and math.isclose(float(np.linalg.norm(t)), 1.0)  # chirality: the sign too; unit t
    assert inliers.shape == (len(kp0),) and inliers.dtype == bool
    assert not (inliers & out).any() and inliers[~out].mean() > 0.75  # the outliers are found out
    assert estimate_relative_pose(kp0[:4], kp1[:4], K0, K1, estimator=estimator) is None
    again = estimate_relative_pose(kp0, kp1, K0, K1, 1.0, 0.99999, 10000, estimator)
    assert np.array_equal(again[0], R) and np.array_equal(again[2], inliers)  # seeded: a run repeats


@pytest.mark.parametrize("estimator", ESTIMATORS)
def test_each_estimator_recovers_the_homography(estimator):
    H = np.array([[1.1, 0.05, 10], [-0.03, 0.95, -5], [1e-4, -2e-4, 1]])
    rng = np.random.default_rng(2)
    kp0 = rng.uniform(0, [640, 480], (200, 2))
    kp1 = cv2.perspectiveTransform(kp0[None], H)[0] + rng.normal(0, 0.5, (200, 2))
    out = rng.random(200) < 0.3
    kp1[out] = rng.uniform(0, [640, 480], (int(out.sum()), 2))
    H_est = estimate_homography(kp0, kp1, threshold=3.0, confidence=0.9999, max_iters=10000, estimator=estimator)
    assert corner_error(H_est, H, 640, 480) < 1.0
    few = estimate_homography(kp0[:3], kp1[:3], threshold=3.0, confidence=0.9999, max_iters=100, estimator=estimator)
    assert few is None


def test_an_unknown_estimator_fails_naming_the_valid_ones(tmp_path):
    kp0, kp1, _ = two_views()
    valid = r"\['opencv', 'poselib', 'pycolmap'\], got 'ransac'"
    with pytest.raises(ConfigError, match=f"estimator must be one of {valid}"):
        estimate_relative_pose(kp0, kp1, K0, K1, estimator="ransac")
    with pytest.raises(ConfigError, match=f"estimator must be one of {valid}"):
        estimate_homography(kp0, kp1, threshold=3, confidence=0.99, max_iters=10, estimator="ransac")
    with pytest.raises(ConfigError, match=f"^benchmark.estimator must be one of {valid}$"):
        RelPoseConfig(estimator="ransac")
    for bench in ("relpose", "hpatches"):  # a config typo fails while the config is parsed, naming the choices
        cfg = compose_eval([f"+benchmark={bench}", "benchmark.estimator=posellib"], str(tmp_path))
        with pytest.raises(
            ConfigError, match=r"estimator: .*'posellib', expected one of \[opencv, poselib, pycolmap\]"
        ):
            evaluate(cfg)


def test_the_default_is_opencv_and_a_missing_package_names_its_extra(monkeypatch, tmp_path):
    assert RelPoseConfig().estimator == HPatchesConfig().estimator == "opencv"
    for bench in ("relpose", "hpatches"):
        assert compose_eval([f"+benchmark={bench}"], str(tmp_path)).benchmark.estimator == "opencv"
    monkeypatch.setitem(sys.modules, "poselib", None)  # None in sys.modules: the import fails
    with pytest.raises(
        MissingResourceError, match=r'^benchmark.estimator=poselib needs poselib: pip install "semavoid\[geometry\]"$'
    ):
        HPatchesConfig(estimator="poselib")
    monkeypatch.setitem(sys.modules, "pycolmap", None)
    with pytest.raises(MissingResourceError, match=r'estimator=pycolmap needs pycolmap: pip install "semavoid\['):
        estimate_relative_pose(*two_views()[:2], K0, K1, estimator="pycolmap")
    assert RelPoseConfig(estimator="opencv").estimator is Estimator.opencv  # opencv needs nothing more


@pytest.mark.parametrize("estimator", ESTIMATORS)
def test_the_relpose_benchmark_runs_with_each_estimator_and_records_it(estimator, tmp_path):
    X, cams = scene(3)
    lines = [pairs_line(f"s/im{i}.png", f"s/im{j}.png", *relative(cams, i, j)) for i, j in [(0, 1), (1, 2), (0, 2)]]
    for k in range(3):
        write_image(tmp_path / "img" / "s" / f"im{k}.png")
    (tmp_path / "pairs.txt").write_text("\n".join(lines) + "\n")
    conf = RelPoseConfig(
        format="pairs", pairs_file=str(tmp_path / "pairs.txt"), images=str(tmp_path / "img"), estimator=estimator
    )
    res = run_relpose(FeatureCache(None, StubExtractor(X, cams)), conf, tmp_path / "out")
    assert res.metrics["acc@1"] == 1.0 and res.metrics["failed"] == 0 and res.info["ransac"]["estimator"] == estimator


def test_hpatches_mha_with_each_estimator_on_the_same_features(tmp_path):
    write_hpatches(tmp_path / "hp")
    over = ["+benchmark=hpatches", "features=sift", "benchmark.max_keypoints=500", f"benchmark.root={tmp_path / 'hp'}"]
    runs = {}
    for estimator in ESTIMATORS:  # one features.h5: only the estimate differs
        runs[estimator] = evaluate(compose_eval([*over, f"benchmark.estimator={estimator}"], str(tmp_path)))["SIFT"]
        assert json.loads((tmp_path / "info.json").read_text())["estimator"] == estimator
    for res in runs.values():
        assert res["mha@5"] >= 0.9 and res["mma@3"] == runs["opencv"]["mma@3"]  # MMA needs no estimate
