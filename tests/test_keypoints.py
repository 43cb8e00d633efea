import torch

from semavoid.keypoints import kept_fraction, nms_mask, on_mask_fraction, select_keypoints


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
