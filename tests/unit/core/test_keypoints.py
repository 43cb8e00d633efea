import pytest
import torch
from kornia.feature.dedode.utils import dedode_denormalize_pixel_coordinates, sample_keypoints

from semavoid.keypoints import (
    coverage_scores,
    kept_fraction,
    nms_mask,
    on_mask_fraction,
    select_keypoints,
    to_pixel_centres,
)


def _clustered_logits(seed: int = 0, b: int = 2, h: int = 48, w: int = 64) -> torch.Tensor:
    """Noise plus a few sharp blobs: plain top-k piles into the blobs, DeDoDe's coverage re-weighting does not."""
    g = torch.Generator().manual_seed(seed)
    yy, xx = torch.meshgrid(torch.arange(h).float(), torch.arange(w).float(), indexing="ij")
    logits = torch.randn(b, 1, h, w, generator=g)
    for i in range(b):
        for cx, cy in torch.rand(4, 2, generator=g) * torch.tensor([w, h]):
            logits[i, 0] += 6 * torch.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / 8)
    return logits


def test_topk_positions_are_x_y_in_descending_order():
    s = torch.zeros(1, 1, 5, 6)
    s[0, 0, 1, 4] = 3.0  # y=1, x=4
    s[0, 0, 3, 0] = 2.0
    kp, sc = select_keypoints(s, 2)
    assert kp.tolist() == [[[4.0, 1.0], [0.0, 3.0]]] and sc.tolist() == [[3.0, 2.0]]


def test_nms_suppresses_neighbours_and_pads_with_minus_inf():
    s = torch.zeros(1, 7, 7)
    s[0, 3, 3], s[0, 3, 4] = 2.0, 1.5
    assert nms_mask(s, 3)[0, 3, 3] and not nms_mask(s, 3)[0, 3, 4]
    kp, sc = select_keypoints(s, 49, nms=7)
    assert torch.isfinite(sc).sum() == 1 and kp[0, 0].tolist() == [3.0, 3.0]


def test_k_is_clipped_and_exclude_and_border_respected():
    s = torch.arange(16.0).view(1, 1, 4, 4)
    kp, sc = select_keypoints(s, 100)
    assert kp.shape == (1, 16, 2)
    ex = torch.zeros(1, 4, 4, dtype=torch.bool)
    ex[0, 3, 3] = True
    kp, _ = select_keypoints(s, 1, exclude=ex)
    assert kp[0, 0].tolist() == [2.0, 3.0]
    kp, _ = select_keypoints(s, 1, border=1)
    assert kp[0, 0].tolist() == [2.0, 2.0]


def test_on_mask_fraction_and_count():
    m = torch.zeros(1, 2, 5, dtype=torch.bool)
    m[0, 1, 3] = True  # row y=1, column x=3: swapping x and y would miss it
    kp = torch.tensor([[[3.0, 1.0], [1.0, 1.0], [0.0, 0.0], [3.0, 0.0]]])
    sc = torch.tensor([[4.0, float("inf"), 2.0, float("-inf")]])  # +inf is a keypoint, -inf is padding
    frac, count = on_mask_fraction(kp, sc, m)
    assert count.item() == 1 and abs(frac.item() - 1 / 3) < 1e-6


def test_kept_fraction_ignores_teacher_points_on_mask():
    m = torch.zeros(1, 10, 10, dtype=torch.bool)
    m[0, 2, 8] = True  # (x=8, y=2) is on the mask; (x=2, y=8) would not be
    t_kp = torch.tensor([[[8.0, 2.0], [5.0, 5.0], [0.0, 0.0]]])
    s_kp = torch.tensor([[[6.0, 6.0], [9.0, 9.0]]])  # reproduces (5,5) within 1.42 px only
    ones = torch.ones(1, 3)
    k = kept_fraction(t_kp, ones, s_kp, torch.ones(1, 2), m, radius=2.0)
    assert abs(k.item() - 0.5) < 1e-6


def test_dedode_selection_reproduces_kornias_sampler():
    logits = _clustered_logits()
    b, _, h, w = logits.shape
    kp, sc = select_keypoints(logits, 300, selection="dedode")
    prob = logits.reshape(b, -1).softmax(-1).reshape(b, h, w)
    k_norm, k_sc = sample_keypoints(prob, num_samples=300)
    # kornia's normalised keypoints -> its pixels (i + 0.5) -> semavoid's pixels (i)
    k_px = to_pixel_centres(dedode_denormalize_pixel_coordinates(k_norm, h, w))
    assert torch.allclose(kp, k_px, atol=1e-3) and torch.equal(sc, k_sc)  # same points, same order, same scores
    assert torch.equal(kp, kp.round())  # integer pixel centres
    assert torch.equal(coverage_scores(logits).flatten(1).topk(300).values, sc)


def test_dedode_selection_ranks_an_isolated_peak_above_a_crowded_higher_one():
    logits = torch.zeros(1, 1, 40, 120)
    logits[0, 0, 18:23, 10:15] = 8.0  # a 5x5 plateau
    logits[0, 0, 20, 100] = 7.0  # one pixel, 1 logit lower, far from the plateau
    kp, _ = select_keypoints(logits, 1, selection="dedode")
    assert kp[0, 0].tolist() == [100.0, 20.0]
    kp, _ = select_keypoints(logits, 1)
    assert 18 <= kp[0, 0, 1] <= 22 and 10 <= kp[0, 0, 0] <= 14  # plain top-k takes the plateau


def test_dedode_selection_fills_the_budget_where_nms_cannot():
    logits = _clustered_logits(1, b=1)
    _, sc = select_keypoints(logits, 48 * 64, selection="dedode")
    _, sc_nms = select_keypoints(logits, 48 * 64, nms=3)
    assert torch.isfinite(sc).all() and torch.isfinite(sc_nms).sum() < 48 * 64 / 4


def test_dedode_selection_with_exclude_and_border_keeps_dedodes_order_of_the_allowed_pixels():
    logits = _clustered_logits(2, b=1)
    h, w = logits.shape[-2:]
    ex = torch.zeros(1, h, w, dtype=torch.bool)
    ex[0, 10:30, 5:40] = True
    full, _ = select_keypoints(logits, h * w, selection="dedode")
    allowed = ~ex[0][full[0, :, 1].long(), full[0, :, 0].long()]
    kp, sc = select_keypoints(logits, 200, selection="dedode", exclude=ex)
    assert torch.isfinite(sc).all() and torch.equal(kp[0], full[0][allowed][:200])
    kp, _ = select_keypoints(logits, 200, selection="dedode", border=4)
    inner = ((full[0] >= 4) & (full[0] <= torch.tensor([w - 5, h - 5]))).all(-1)
    assert torch.equal(kp[0], full[0][inner][:200])


def test_dedode_selection_never_picks_nan_pixels_and_refuses_nms():
    logits = _clustered_logits(3, b=1)
    logits[0, 0, :5] = float("nan")
    kp, sc = select_keypoints(logits, 48 * 64, selection="dedode")
    valid = sc > float("-inf")
    assert valid.sum() == 48 * 64 - 5 * 64 and (kp[0][valid[0]][:, 1] >= 5).all()
    with pytest.raises(ValueError, match="takes no NMS"):
        select_keypoints(logits, 10, selection="dedode", nms=3)
    with pytest.raises(ValueError, match=r"one of \['nms', 'dedode'\]"):
        select_keypoints(logits, 10, selection="nmss")
