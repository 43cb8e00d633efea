"""One pixel convention for MMA/MHA: the same physical points reach the same scores whichever code reported them."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from kornia.feature.dedode.utils import dedode_denormalize_pixel_coordinates, sample_keypoints
from skimage import data as skdata

from semavoid.detectors.loading import load_detector
from semavoid.eval.core.cache import FeatureCache
from semavoid.eval.geometry import estimate_homography
from semavoid.eval.hpatches.benchmark import HPatchesConfig, run_hpatches
from semavoid.eval.hpatches.metrics import corner_error, match_accuracy, reprojection_errors, warp_points
from semavoid.eval.hpatches.synthetic import write_homography_sequences
from semavoid.features import FeatureMethod, Features, PlainExtractor
from semavoid.features.dense import DetectorFeatures
from semavoid.features.descriptors import build_descriptor
from semavoid.keypoints import to_pixel_centres

# x3 zoom about (50, 40) with a little perspective: the half-pixel shift moves a point by ~|(J - I)(0.5, 0.5)| = 1.4 px
ZOOM = np.array([[3.0, 0.05, -100.0], [0.02, 3.0, -80.0], [1e-5, 2e-5, 1.0]])


def test_half_pixel_points_reach_the_same_mma_and_mha_once_converted():
    ys, xs = np.mgrid[5:80:7, 5:100:7]
    kp0 = np.stack([xs.ravel(), ys.ravel()], 1).astype(np.float64)  # semavoid's convention: pixel i at i
    kp1 = warp_points(kp0, ZOOM)
    half0, half1 = kp0 + 0.5, kp1 + 0.5  # the same physical points as kornia's DeDoDe.forward reports them
    exact = match_accuracy(reprojection_errors(kp0, kp1, ZOOM), [1.0])[1.0]
    naive = match_accuracy(reprojection_errors(half0, half1, ZOOM), [1.0])[1.0]
    fixed = match_accuracy(reprojection_errors(to_pixel_centres(half0), to_pixel_centres(half1), ZOOM), [1.0])[1.0]
    assert exact == fixed == 1.0 and naive == 0.0
    est = dict(threshold=1.0, confidence=0.9999, max_iters=1000)
    converted = estimate_homography(to_pixel_centres(half0), to_pixel_centres(half1), **est)
    assert corner_error(converted, ZOOM, 100, 80) < 1e-3
    assert corner_error(estimate_homography(half0, half1, **est), ZOOM, 100, 80) > 1.0  # MHA@1 would fail


class KorniaSampled(FeatureMethod):
    """An adapter: the demo teacher's logits sampled by kornia's DeDoDe code, whose pixels are ``i + 0.5``.

    Descriptors are computed at the physical points; ``convert=False`` reports kornia's coordinates unconverted.
    """

    def __init__(self, max_keypoints: int, convert: bool):
        super().__init__(max_keypoints)
        self.detector, self.convert = load_detector("demo-teacher").eval(), convert
        self.descriptor = build_descriptor({"name": "sift", "size": 12})

    @torch.no_grad()
    def extract(self, image: np.ndarray, exclude: np.ndarray | None = None) -> Features:
        h, w = image.shape[:2]
        logits = self.detector(torch.from_numpy(image).permute(2, 0, 1)[None].float() / 255)
        prob = logits.reshape(1, h * w).softmax(-1).reshape(1, h, w)
        normalised, scores = sample_keypoints(prob, num_samples=self.max_keypoints)
        half = dedode_denormalize_pixel_coordinates(normalised, h, w)[0].numpy()
        points = to_pixel_centres(half)
        desc, kept = self.descriptor.describe(image, points)
        reported = points if self.convert else half
        return Features(reported[kept].astype(np.float32), scores[0].numpy()[kept], np.ascontiguousarray(desc[:, kept]))


def _hpatches(method: FeatureMethod, root, out) -> dict[str, float]:
    with FeatureCache(None, PlainExtractor(method)) as cache:
        conf = HPatchesConfig(root=str(root), sequences=None, magsac_max_iters=200)  # MHA is not what is tested
        return run_hpatches(cache, conf, out).metrics


@pytest.mark.slow
def test_hpatches_scores_do_not_depend_on_the_code_that_reported_the_points(tmp_path):
    write_homography_sequences(tmp_path / "hp", {"v_astronaut": skdata.astronaut()}, size=(160, 120), strength=0.2)
    dense = DetectorFeatures("demo-teacher", {"name": "sift", "size": 12}, 300, selection="dedode")
    ours = _hpatches(dense, tmp_path / "hp", tmp_path)  # measured: mma@1 0.327, mma@3 0.765 (5 pairs)
    adapter = _hpatches(KorniaSampled(300, convert=True), tmp_path / "hp", tmp_path)
    naive = _hpatches(KorniaSampled(300, convert=False), tmp_path / "hp", tmp_path)
    assert adapter == ours and ours["mma@3"] > 0.3  # a real matching problem, scored identically
    # without the conversion H_1_k is applied half a pixel off (measured: mma@1 0.331, mma@3 0.758)
    assert naive["mma@1"] != ours["mma@1"] and naive["mma@3"] != ours["mma@3"]
