import math

import pytest
import torch

from semavoid.distill.peaks import keypoint_neighbourhoods, teacher_keypoints
from semavoid.losses import logit_preservation, mask_probability_mass, masked_distillation_kl, masked_kl_per_image


def reference_kl(t: torch.Tensor, s: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    """The paper's recipe written literally in float64: softmax, zero, renormalise, KL."""
    t, s = t.double().flatten(1), s.double().flatten(1)
    pt = torch.softmax(t, 1) * (~m.flatten(1))
    pt = pt / pt.sum(1, keepdim=True)
    ps = torch.softmax(s, 1)
    terms = torch.where(pt > 0, pt * (pt.log() - ps.log()), torch.zeros_like(pt))
    return terms.sum(1)


def test_hand_computed_two_by_two():
    t = torch.tensor([[[[0.0, math.log(2.0)], [math.log(3.0), math.log(4.0)]]]])  # softmax = [1,2,3,4]/10
    s = torch.zeros(1, 1, 2, 2)  # uniform 1/4
    m = torch.tensor([[[False, False], [False, True]]])  # drop the 4 -> target [1,2,3]/6
    expected = sum(p * math.log(p / 0.25) for p in (1 / 6, 2 / 6, 3 / 6))
    assert masked_distillation_kl(t, s, m).item() == pytest.approx(expected, rel=1e-6)


def test_matches_float64_reference_and_accepts_both_layouts():
    g = torch.Generator().manual_seed(0)
    t, s = torch.randn(3, 1, 9, 7, generator=g) * 4, torch.randn(3, 1, 9, 7, generator=g) * 4
    m = torch.rand(3, 9, 7, generator=g) > 0.6
    ref = reference_kl(t, s, m).mean()
    assert masked_distillation_kl(t, s, m).double().item() == pytest.approx(ref.item(), rel=1e-5)
    assert masked_distillation_kl(t[:, 0], s[:, 0], m[:, None]).item() == pytest.approx(ref.item(), rel=1e-5)


def test_invariant_to_constant_offsets():
    g = torch.Generator().manual_seed(1)
    t, s = torch.randn(2, 1, 8, 8, generator=g), torch.randn(2, 1, 8, 8, generator=g)
    m = torch.rand(2, 8, 8, generator=g) > 0.5
    base = masked_distillation_kl(t, s, m)
    assert masked_distillation_kl(t + 50.0, s, m).item() == pytest.approx(base.item(), rel=1e-4)
    assert masked_distillation_kl(t, s - 1000.0, m).item() == pytest.approx(base.item(), rel=1e-4)


def test_zero_when_student_equals_masked_teacher():
    g = torch.Generator().manual_seed(2)
    t = torch.randn(2, 1, 6, 6, generator=g)
    m = torch.rand(2, 6, 6, generator=g) > 0.5
    s = t.masked_fill(m[:, None], -1e4)
    assert masked_distillation_kl(t, s, m).item() == pytest.approx(0.0, abs=1e-6)


def test_all_masked_image_is_excluded_and_counted():
    t, s = torch.randn(3, 1, 4, 4), torch.randn(3, 1, 4, 4, requires_grad=True)
    m = torch.zeros(3, 4, 4, dtype=torch.bool)
    m[1] = True
    loss, excluded = masked_distillation_kl(t, s, m, return_excluded=True)
    assert excluded.item() == 1 and torch.isfinite(loss)
    ref = reference_kl(t[[0, 2]], s.detach()[[0, 2]], m[[0, 2]]).mean()
    assert loss.item() == pytest.approx(ref.item(), rel=1e-5)


def test_all_images_excluded_gives_zero_with_grad_graph():
    s = torch.randn(2, 1, 4, 4, requires_grad=True)
    loss, excluded = masked_distillation_kl(
        torch.randn(2, 1, 4, 4), s, torch.ones(2, 4, 4, dtype=torch.bool), return_excluded=True
    )
    assert loss.item() == 0.0 and excluded.item() == 2 and loss.requires_grad
    loss.backward()
    assert torch.equal(s.grad, torch.zeros_like(s))


def test_teacher_mass_only_on_mask_means_no_target():
    t = torch.full((1, 1, 3, 3), float("-inf"))
    t[0, 0, 1, 1] = 0.0
    m = torch.zeros(1, 3, 3, dtype=torch.bool)
    m[0, 1, 1] = True
    res = masked_kl_per_image(t, torch.zeros(1, 1, 3, 3), m)
    assert not res.valid.item() and not res.nonfinite.item()


def test_nan_teacher_is_excluded_and_flagged():
    t = torch.randn(2, 1, 4, 4)
    t[0, 0, 0, 0] = float("nan")
    res = masked_kl_per_image(t, torch.randn(2, 1, 4, 4), torch.zeros(2, 4, 4, dtype=torch.bool))
    assert res.nonfinite.tolist() == [True, False] and res.valid.tolist() == [False, True]
    assert torch.isfinite(res.kl).all()


def test_gradients_reach_only_the_student():
    t = torch.randn(2, 1, 5, 5, requires_grad=True)
    s = torch.randn(2, 1, 5, 5, requires_grad=True)
    masked_distillation_kl(t, s, torch.rand(2, 5, 5) > 0.5).backward()
    assert t.grad is None and s.grad is not None and torch.isfinite(s.grad).all()


def test_masked_pixels_get_pushed_down():
    t, s = torch.zeros(1, 1, 4, 4), torch.zeros(1, 1, 4, 4, requires_grad=True)
    m = torch.zeros(1, 4, 4, dtype=torch.bool)
    m[0, :2] = True
    masked_distillation_kl(t, s, m).backward()
    assert (s.grad[0, 0, :2] > 0).all() and (s.grad[0, 0, 2:] < 0).all()  # descent lowers masked logits


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
def test_half_precision_and_huge_logits_stay_finite(dtype):
    t = (torch.randn(2, 1, 16, 16) * 1e4).to(dtype)
    s = (torch.randn(2, 1, 16, 16) * 1e4).to(dtype).requires_grad_(True)
    loss = masked_distillation_kl(t, s, torch.rand(2, 16, 16) > 0.3)
    loss.backward()
    assert loss.dtype == torch.float32 and torch.isfinite(loss) and torch.isfinite(s.grad).all()


def test_shape_and_dtype_errors():
    with pytest.raises(ValueError):
        masked_distillation_kl(torch.zeros(1, 2, 4, 4), torch.zeros(1, 2, 4, 4), torch.zeros(1, 4, 4, dtype=bool))
    with pytest.raises(TypeError):
        masked_distillation_kl(torch.zeros(1, 4, 4), torch.zeros(1, 4, 4), torch.zeros(1, 4, 4))
    with pytest.raises(ValueError):
        masked_distillation_kl(torch.zeros(1, 4, 4), torch.zeros(1, 4, 5), torch.zeros(1, 4, 4, dtype=bool))


def test_mask_probability_mass():
    s = torch.zeros(1, 1, 2, 2)
    m = torch.tensor([[[True, False], [False, False]]])
    assert mask_probability_mass(s, m).item() == pytest.approx(0.25)


def test_minus_inf_student_logit_on_a_masked_pixel_is_not_nan():
    t = torch.zeros(1, 1, 2, 2)
    s = torch.zeros(1, 1, 2, 2)
    s[0, 0, 0, 0] = float("-inf")  # e.g. an fp16 overflow on a pixel the target never covers
    m = torch.zeros(1, 2, 2, dtype=torch.bool)
    m[0, 0, 0] = True
    s.requires_grad_(True)
    loss = masked_distillation_kl(t, s, m)
    loss.backward()
    assert torch.isfinite(loss) and loss.item() == pytest.approx(0.0, abs=1e-6) and torch.isfinite(s.grad).all()


def test_logit_preservation_ignores_constants_and_masked_pixels():
    g = torch.Generator().manual_seed(3)
    t = torch.randn(2, 1, 8, 8, generator=g)
    m = torch.rand(2, 8, 8, generator=g) > 0.6
    m[1] = True  # an image without unmasked pixels contributes 0
    s = (t + 5.0 + torch.where(m[:, None], 7.0 * torch.randn(2, 1, 8, 8, generator=g), 0.0)).requires_grad_()
    loss = logit_preservation(t, s, m)
    assert loss.item() == pytest.approx(0.0, abs=1e-10)
    d = torch.randn(8, 8, generator=g)
    s2 = t.clone()
    s2[0, 0] += d
    # the population variance of the difference over image 0's unmasked pixels, halved by the empty image 1
    assert logit_preservation(t, s2, m).item() == pytest.approx(d[~m[0]].var(unbiased=False).item() / 2, rel=1e-5)
    s2.requires_grad_()
    logit_preservation(t, s2, m).backward()
    assert torch.all(s2.grad[m[:, None]] == 0) and s2.grad[~m[:, None]].abs().sum() > 0


def test_keypoint_neighbourhoods_cover_the_top_keypoints_off_the_mask():
    t = torch.full((1, 1, 16, 16), -5.0)
    t[0, 0, 3, 3], t[0, 0, 10, 12], t[0, 0, 12, 4] = 3.0, 2.0, 9.0  # the strongest lies on the mask
    m = torch.zeros(1, 16, 16, dtype=torch.bool)
    m[0, 12, 4] = True
    near = keypoint_neighbourhoods(*teacher_keypoints(t, m, 2), (16, 16))
    expected = torch.zeros(16, 16, dtype=torch.bool)
    expected[1:6, 1:6] = expected[8:13, 10:15] = True
    assert torch.equal(near[0], expected)
