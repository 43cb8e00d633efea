"""Ground-truth correspondences of the embedded courtyard (semavoid.maps.truth)."""

from __future__ import annotations

import numpy as np
import pytest

from semavoid.maps.scene import MultiViewConfig, render_multiview_scene
from semavoid.maps.truth import match_errors, true_positions


@pytest.fixture(scope="module")
def scene():
    return render_multiview_scene(0, MultiViewConfig(views=3, queries=0, height=72, width=96))


def _project(scene, view: int, xyz: np.ndarray) -> np.ndarray:
    x = scene.K @ (scene.rotations[view] @ xyz + scene.translations[view])
    return x[:2] / x[2]


def test_true_positions_are_the_projections_of_the_same_world_point(scene):
    # a world point on the ground plane (z = 0) near the courtyard's centre, seen by every view
    xyz = np.array([0.3, 4.2, 0.0])
    a, b = 0, 2
    got = true_positions(scene, a, b, _project(scene, a, xyz)[None])[0]
    np.testing.assert_allclose(got, _project(scene, b, xyz), atol=1e-6)


def test_round_trip_and_unknown_positions(scene):
    ys, xs = np.nonzero(scene.surfaces[0] >= 0)
    kp = np.stack([xs, ys], 1)[::37].astype(float)
    there = true_positions(scene, 0, 1, kp)
    known = np.isfinite(there).all(1)
    assert known.mean() > 0.5
    back = true_positions(scene, 1, 0, there[known])
    ok = np.isfinite(back).all(1)
    # back on the same plane (the nearest pixel of `there` may see a nearer plane only at an occlusion edge)
    assert ok.mean() > 0.9
    np.testing.assert_allclose(back[ok], kp[known][ok], atol=1e-6)
    outside = true_positions(scene, 0, 1, np.array([[-5.0, 3.0], [np.nan, 1.0]]))
    assert np.isnan(outside).all()
    sky = np.argwhere(scene.surfaces[0] < 0)
    if len(sky):  # a pixel that sees the sky has no true position
        assert np.isnan(true_positions(scene, 0, 1, sky[:1, ::-1].astype(float))).all()


def test_match_errors_measure_the_offset_from_the_truth(scene):
    kp_a = np.array([[40.0, 50.0], [60.0, 45.0]])
    truth = true_positions(scene, 0, 1, kp_a)
    assert np.isfinite(truth).all()
    kp_b = truth + np.array([[3.0, 4.0], [0.0, 0.0]])
    errors = match_errors(scene, 0, 1, kp_a, kp_b, np.array([[0, 0], [1, 1], [0, 1]]))
    np.testing.assert_allclose(errors[:2], [5.0, 0.0], atol=1e-9)
    assert errors[2] == pytest.approx(np.linalg.norm(truth[0] - kp_b[1]))
