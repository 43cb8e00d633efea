"""HPatches counts a match or a homography at exactly ``t`` px as correct (``<= t``), as ALIKE's / D2-Net's code."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from semavoid.eval.core.cache import FeatureCache
from semavoid.eval.hpatches import benchmark as bench_hpatches
from semavoid.eval.hpatches.benchmark import HPatchesConfig, run_hpatches
from semavoid.eval.hpatches.metrics import match_accuracy
from semavoid.features import FeatureMethod, Features, PlainExtractor

# whole-pixel offsets of lengths exactly 1, 3 and 5 px (a 3-4-5 triangle for the diagonal one)
OFFSETS = np.array([[1.0, 0.0], [0.0, 3.0], [3.0, 4.0]])
# the estimated homography of pairs (1, 2)..(1, 6): translations with mean corner errors of 1, 3, 5, 6 and 0 px
TRANSLATIONS = [(1.0, 0.0), (0.0, 3.0), (3.0, 4.0), (0.0, 6.0), (0.0, 0.0)]


class ShiftedGrid(FeatureMethod):
    """Keypoints on whole pixels of a grid; in image ``k > 1`` (its grey value is ``k``) each is moved by one of
    :data:`OFFSETS` in turn, so under the identity its reprojection error is exactly 1, 3 or 5 px. Descriptor
    ``i`` is the same one-hot vector in every image, so mutual nearest neighbours pair keypoint ``i`` with ``i``."""

    def extract(self, image: np.ndarray, exclude: np.ndarray | None = None) -> Features:
        ys, xs = np.mgrid[8:40:8, 8:56:8]
        grid = np.stack([xs.ravel(), ys.ravel()], 1).astype(np.float32)
        n = len(grid)
        if int(image[0, 0, 0]) > 1:
            grid = grid + np.resize(OFFSETS, (n, 2)).astype(np.float32)
        scores = np.linspace(1.0, 0.5, n, dtype=np.float32)
        return Features(grid, scores, np.eye(n, dtype=np.float32))


def _identity_sequence(root) -> None:
    seq = root / "v_identity"
    seq.mkdir(parents=True)
    for k in range(1, 7):
        cv2.imwrite(str(seq / f"{k}.png"), np.full((48, 64, 3), k, np.uint8))
        if k > 1:
            np.savetxt(seq / f"H_1_{k}", np.eye(3))


def test_match_accuracy_counts_an_error_of_exactly_t():
    assert match_accuracy(np.array([1.0, 3.0, 5.0]), [1, 3, 5]) == {1.0: 1 / 3, 3.0: 2 / 3, 5.0: 1.0}


def test_hpatches_counts_whole_pixel_errors_of_exactly_t_on_an_identity_pair(tmp_path, monkeypatch):
    """MMA from real matches with errors of exactly 1, 3, 5 px; MHA from estimates whose corner errors are exactly
    1, 3, 5, 6, 0 px (MAGSAC is replaced by those translations: its estimate is only near an integer error)."""
    _identity_sequence(tmp_path / "hp")
    estimates = iter(TRANSLATIONS)

    def translation(kp0, kp1, **_):
        H = np.eye(3)
        H[:2, 2] = next(estimates)
        return H

    monkeypatch.setattr(bench_hpatches, "estimate_homography", translation)
    with FeatureCache(None, PlainExtractor(ShiftedGrid(100))) as cache:
        res = run_hpatches(cache, HPatchesConfig(root=str(tmp_path / "hp"), sequences=None), tmp_path)
    m = res.metrics
    assert m["pairs"] == 5 and m["matches_mean"] == 24
    # a third of each pair's matches at 1 px, a third at 3, a third at 5 (`< t` would give 0, 1/3, 2/3)
    assert (m["mma@1"], m["mma@3"], m["mma@5"]) == pytest.approx((1 / 3, 2 / 3, 1.0))
    assert [r["corner_error"] for r in res.rows] == [1.0, 3.0, 5.0, 6.0, 0.0]
    assert (m["mha@1"], m["mha@3"], m["mha@5"]) == pytest.approx((2 / 5, 3 / 5, 4 / 5))  # `<`: 1/5, 2/5, 3/5
    assert res.curves["mma"][1][:5] == pytest.approx([1 / 3, 1 / 3, 2 / 3, 2 / 3, 1.0])
    assert res.curves["mha"][1][:6] == pytest.approx([2 / 5, 2 / 5, 3 / 5, 3 / 5, 4 / 5, 1.0])
