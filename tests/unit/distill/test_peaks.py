"""The peak term: each of the teacher's keypoints should stay the strict maximum of its window in the student's map."""

from __future__ import annotations

import pytest
import torch

from semavoid.config import LossConfig
from semavoid.distill.objective import objective_from_maps
from semavoid.distill.peaks import peak_prominence_hinge, teacher_keypoints


def one_peak(value_beside: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """A 12x12 map with a keypoint of 3.0 at (x=5, y=6), a neighbour 2 px to its right, and that keypoint."""
    s = torch.zeros(1, 1, 12, 12)
    s[0, 0, 6, 5], s[0, 0, 6, 7] = 3.0, value_beside
    return s, torch.tensor([[[5, 6]]]), torch.tensor([[True]])


def test_the_hinge_is_zero_once_the_keypoint_tops_its_window_by_the_margin():
    s, kps, ok = one_peak(2.5)
    assert peak_prominence_hinge(s, kps, ok, margin=0.5).item() == 0.0
    assert peak_prominence_hinge(s, kps, ok, margin=0.75).item() == pytest.approx(0.25)


def test_the_hinge_raises_the_keypoint_and_lowers_the_neighbour_that_outshines_it():
    s, kps, ok = one_peak(3.5)
    s.requires_grad_()
    loss = peak_prominence_hinge(s, kps, ok, margin=0.25)
    assert loss.item() == pytest.approx(0.75)
    loss.backward()
    grad = s.grad[0, 0]
    assert grad[6, 5] == -1 and grad[6, 7] == 1 and grad.abs().sum() == 2


def test_a_neighbour_outside_the_window_does_not_count():
    s, kps, ok = one_peak(0.0)
    s[0, 0, 6, 8] = 9.0  # 3 px away: outside the 5x5 window
    assert peak_prominence_hinge(s, kps, ok, margin=0.25).item() == 0.0
    assert peak_prominence_hinge(s, kps, ok, margin=0.25, window=7).item() == pytest.approx(6.25)


def test_corner_keypoints_and_invalid_ones():
    s = torch.full((2, 1, 8, 8), -3.0)
    s[0, 0, 0, 0] = -1.0  # a corner keypoint: the window is clipped at the border (zero padding would outshine it)
    kps = torch.tensor([[[0, 0], [4, 4]], [[3, 3], [3, 3]]])
    ok = torch.tensor([[True, False], [False, False]])
    assert peak_prominence_hinge(s, kps, ok, margin=0.5).item() == 0.0
    assert peak_prominence_hinge(s, kps, torch.zeros_like(ok), margin=0.5).item() == 0.0
    with pytest.raises(ValueError, match=r"\(B,1,H,W\)"):
        peak_prominence_hinge(s[:, 0], kps, ok, margin=0.5)


def test_teacher_keypoints_are_taken_off_the_mask():
    t = torch.full((1, 1, 16, 16), -5.0)
    t[0, 0, 3, 3], t[0, 0, 12, 4] = 3.0, 9.0
    m = torch.zeros(1, 16, 16, dtype=torch.bool)
    m[0, 12, 4] = True
    kps, ok = teacher_keypoints(t, m, 3)
    assert kps.dtype == torch.long and kps[0, 0].tolist() == [3, 3] and ok[0, 0]
    assert not (kps[0][ok[0]] == torch.tensor([4, 12])).all(dim=1).any()


@pytest.mark.parametrize("terms", [{"peak_weight": 1.0}, {"preserve_weight": 1.0, "preserve_keypoints": 4}])
def test_a_non_finite_teacher_image_leaves_the_keypoint_terms_finite(terms):
    g = torch.Generator().manual_seed(0)
    t, s = torch.randn(2, 1, 16, 16, generator=g), torch.randn(2, 1, 16, 16, generator=g).requires_grad_()
    t[0, 0, 5, 5] = float("nan")  # skip_image: this image leaves the loss, and must not poison the others
    mask = torch.zeros(2, 16, 16, dtype=torch.bool)
    out = objective_from_maps(LossConfig(nonfinite_teacher="skip_image", **terms), t, s, mask)
    out.loss.backward()
    assert torch.isfinite(out.loss) and out.loss > 0
    assert torch.isfinite(s.grad).all() and s.grad[0].abs().sum() == 0
