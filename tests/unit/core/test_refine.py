"""Subpixel keypoint refinement (semavoid.refine) and the feature method's ``refine`` option."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from semavoid.errors import ConfigError
from semavoid.features.dense import DetectorFeatures
from semavoid.keypoints import select_keypoints
from semavoid.refine import REFINEMENTS, refine_keypoints

METHODS = ("quadratic", "softargmax")


def _log_gaussian(centre: tuple[float, float], sigma: float = 0.6, size: tuple[int, int] = (20, 24)) -> torch.Tensor:
    """Logits ``(1,1,H,W)`` whose softmax is a Gaussian sampled around ``centre`` ``(x, y)``."""
    yy, xx = torch.meshgrid(torch.arange(size[0]).float(), torch.arange(size[1]).float(), indexing="ij")
    return (-((xx - centre[0]) ** 2 + (yy - centre[1]) ** 2) / (2 * sigma**2))[None, None]


@pytest.mark.parametrize("refine", METHODS)
def test_a_subpixel_peak_is_recovered(refine):
    logits = _log_gaussian((10.3, 7.8))
    kp, _ = select_keypoints(logits, 1, nms=3)
    assert kp.tolist() == [[[10.0, 8.0]]]  # the whole-pixel keypoint
    refined = refine_keypoints(logits, kp, refine)
    assert refined.dtype == torch.float32 and refined.shape == (1, 1, 2)
    assert torch.allclose(refined, torch.tensor([[[10.3, 7.8]]]), atol=0.1)


@pytest.mark.parametrize("refine", METHODS)
def test_integer_peaks_stay_put_and_none_is_the_identity(refine):
    logits = torch.cat([_log_gaussian((5.0, 6.0)), _log_gaussian((17.0, 3.0))])  # a batch of two maps
    kp = torch.tensor([[[5.0, 6.0]], [[17.0, 3.0]]])
    assert torch.allclose(refine_keypoints(logits, kp, refine), kp, atol=1e-5)
    assert torch.equal(refine_keypoints(logits, kp, "none"), kp)


@pytest.mark.parametrize("refine", METHODS)
def test_borders_flat_and_non_finite_windows_give_finite_offsets_inside_the_pixel(refine):
    h, w = 6, 7
    corners = torch.tensor([[[0.0, 0.0], [w - 1, h - 1], [0.0, 3.0], [3.0, 0.0], [3.0, 3.0]]])
    rising = torch.arange(w).float().expand(h, w)[None, None].clone()  # the peak beyond the right border
    flat = torch.zeros(1, 1, h, w)
    holes = rising.clone()
    holes[0, 0, 3, 2], holes[0, 0, 2, 3], holes[0, 0, 3, 4] = float("nan"), float("-inf"), float("inf")
    for logits in (rising, flat, holes):
        out = refine_keypoints(logits, corners, refine)
        assert torch.isfinite(out).all()
        assert (out - corners).abs().max() < 0.5  # each keypoint keeps its nearest pixel
        assert torch.equal(out.round(), corners)
    assert torch.equal(refine_keypoints(flat, corners, refine), corners)  # a flat window does not move
    # a keypoint on the left or right border is not moved across it: its window is clipped symmetrically
    edge = refine_keypoints(rising, corners, refine)
    assert edge[0, 0, 0] == 0.0 and edge[0, 1, 0] == w - 1 and edge[0, 2, 0] == 0.0
    empty = refine_keypoints(flat, torch.zeros(1, 0, 2), refine)
    assert empty.shape == (1, 0, 2)


def test_softargmax_radius_and_bad_arguments():
    logits = _log_gaussian((10.3, 7.8), sigma=1.0)
    kp = torch.tensor([[[10.0, 8.0]]])
    near = refine_keypoints(logits, kp, "softargmax", radius=1)
    wide = refine_keypoints(logits, kp, "softargmax", radius=3)
    # a broad peak: the 3x3 window underestimates the offset, a wider one recovers it
    assert (wide - torch.tensor([[[10.3, 7.8]]])).abs().max() < (near - torch.tensor([[[10.3, 7.8]]])).abs().max()
    with pytest.raises(ValueError, match="refine must be one of"):
        refine_keypoints(logits, kp, "bicubic")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="radius"):
        refine_keypoints(logits, kp, "softargmax", radius=0)


def test_the_feature_option_refines_enters_the_identity_and_refuses_unknown_values():
    spec, desc = {"name": "tiny_cnn", "width": 4}, {"name": "sift"}
    torch.manual_seed(0)
    plain = DetectorFeatures(spec, desc, max_keypoints=16)
    torch.manual_seed(0)
    refined = DetectorFeatures(spec, desc, max_keypoints=16, refine="quadratic")
    assert plain.identity()["refine"] == "none"
    assert refined.identity()["refine"] == "quadratic" and refined.identity() != plain.identity()
    image = np.random.default_rng(0).integers(0, 256, (32, 40, 3), dtype=np.uint8)
    a, b = plain.extract(image), refined.extract(image)
    assert np.array_equal(a.scores, b.scores)  # the same pixels, in the same order
    assert np.array_equal(np.rint(b.keypoints), a.keypoints) and not np.array_equal(a.keypoints, b.keypoints)
    with pytest.raises(ConfigError, match=r"refine must be one of \['none', 'quadratic', 'softargmax'\]"):
        DetectorFeatures(spec, desc, max_keypoints=16, refine="gaussian")
    assert REFINEMENTS == ("none", "quadratic", "softargmax")


def test_semavoid_detect_takes_refine(tmp_path):
    import cv2
    import h5py
    from hydra import compose, initialize_config_module

    from semavoid.cli.detect import detect

    image = np.random.default_rng(1).integers(0, 256, (48, 64, 3), dtype=np.uint8)
    (tmp_path / "in").mkdir()
    cv2.imwrite(str(tmp_path / "in" / "a.png"), image)
    base = ["detector=demo-teacher", f"input={tmp_path / 'in'}", "max_keypoints=32"]
    with initialize_config_module("semavoid.conf", version_base="1.3"):
        refined = compose("detect", [*base, f"output={tmp_path / 'r.h5'}", "refine=softargmax"])
        bad = compose("detect", [*base, f"output={tmp_path / 'b.h5'}", "refine=gaussian"])
    detect(refined)
    with h5py.File(tmp_path / "r.h5") as f:
        kp = f["a.png"]["keypoints"][()]
    assert len(kp) == 32 and not np.array_equal(kp, np.rint(kp))
    with pytest.raises(ConfigError, match="refine must be one of"):
        detect(bad)
