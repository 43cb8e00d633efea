"""semavoid's DeDoDe-L and DeDoDe-B see the image kornia's ``DeDoDe`` sees: normalised, then padded to 14.

Sizes are multiples of neither 8 nor 14, so a pad to 8 (the VGG stride) shows the network another bottom/right
border than kornia's ``_preprocess`` and moves keypoints and descriptors all over the image, not only at the border.
"""

from __future__ import annotations

import cv2
import kornia.feature as KF
import numpy as np
import pytest
import torch
from kornia.feature.dedode.utils import dedode_denormalize_pixel_coordinates
from skimage import data as skdata

from semavoid.detectors import DeDoDeL
from semavoid.features.dense import DetectorFeatures
from semavoid.features.descriptors import DeDoDeDescriptor
from semavoid.keypoints import to_pixel_centres

K = 1000


@pytest.fixture(scope="module")
def kornia_dedode() -> KF.DeDoDe:
    """kornia's DeDoDe-L + DeDoDe-B with random weights (``B``: ``G`` would fetch DINOv2), float32, eval mode."""
    torch.manual_seed(0)
    return KF.DeDoDe(detector_model="L", descriptor_model="B", amp_dtype=torch.float32).eval()


@pytest.fixture(scope="module")
def our_dedode(kornia_dedode) -> DeDoDeL:
    """semavoid's DeDoDe-L holding a copy of kornia's detector weights."""
    ours = DeDoDeL(amp_dtype="float32")
    ours.net.load_state_dict(kornia_dedode.detector.state_dict())
    return ours.eval()


def _photo(name: str, h: int, w: int) -> np.ndarray:
    return cv2.resize(getattr(skdata, name)(), (w, h), interpolation=cv2.INTER_AREA)


def _as_tensor(image: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(image).permute(2, 0, 1)[None].float() / 255


@pytest.mark.slow  # two DeDoDe-L passes per size: about 10 s of CPU time each
@pytest.mark.parametrize(("photo", "h", "w"), [("astronaut", 400, 448), ("chelsea", 333, 517)])
def test_dedode_selection_returns_kornias_keypoints_and_scores(kornia_dedode, our_dedode, photo, h, w):
    """``selection=dedode`` on semavoid's DeDoDe-L (kornia's weights copied in) against ``DeDoDe.detect``.

    kornia's ``sample_keypoints`` is deterministic despite its name: the top-k of the coverage-weighted softmax, no
    random draw. So the two top-1000 are compared as sets of pixels (kornia's normalised points converted to
    semavoid's integer pixel centres, within 0.5 px) with the score of each pixel. Padded to 8 instead, 5-10% of
    semavoid's top-1000 are not kornia's.
    """
    image = _photo(photo, h, w)
    feats = DetectorFeatures(our_dedode, None, max_keypoints=K, selection="dedode").extract(image)
    normalised, scores = kornia_dedode.detect(_as_tensor(image), n=K)
    theirs = to_pixel_centres(dedode_denormalize_pixel_coordinates(normalised, h, w))[0].double().numpy()
    assert np.abs(theirs - theirs.round()).max() < 1e-3  # kornia's pixel i + 0.5 is semavoid's pixel i
    assert np.array_equal(feats.keypoints, feats.keypoints.round()) and len(feats) == K
    their_score = {(int(x), int(y)): s for (x, y), s in zip(theirs.round(), scores[0].tolist())}
    our_score = {(int(x), int(y)): s for (x, y), s in zip(feats.keypoints, feats.scores.tolist())}
    assert set(our_score) == set(their_score)
    pixels = sorted(our_score)
    assert np.allclose([our_score[p] for p in pixels], [their_score[p] for p in pixels], rtol=1e-4, atol=0)


def test_dedode_b_descriptors_are_kornias(kornia_dedode, tmp_path):
    """DeDoDe-B at semavoid's keypoints = kornia's ``describe`` at the same points (L2-normalised), 75x101."""
    torch.save(kornia_dedode.descriptor.state_dict(), tmp_path / "dedode_descriptor_B.pth")
    ours = DeDoDeDescriptor(str(tmp_path / "dedode_descriptor_B.pth"), kind="B")
    image = _photo("coffee", 75, 101)
    ys, xs = np.mgrid[0:75:6, 0:101:7]
    kp = np.stack([xs.ravel(), ys.ravel()], 1).astype(np.float32)  # semavoid's pixels, borders included
    desc, kept = ours.describe(image, kp)
    grid = torch.from_numpy((kp + 0.5) / np.array([101, 75], np.float32) * 2 - 1)[None]  # detect's normalised form
    theirs = torch.nn.functional.normalize(kornia_dedode.describe(_as_tensor(image), grid)[0], dim=-1).T.numpy()
    assert kept.all() and np.abs(desc - theirs).max() < 1e-5
