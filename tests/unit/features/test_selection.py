"""``selection=dedode``: kornia's DeDoDe keypoints from semavoid's DeDoDe-L, and full budgets on VOC-size images."""

from __future__ import annotations

import json

import cv2
import h5py
import numpy as np
import pytest
import torch
from skimage import data as skdata

from semavoid.cli.evaluate import evaluate
from semavoid.detectors import build_detector
from semavoid.errors import ConfigError
from semavoid.eval.avoidance.data import voc_colormap
from semavoid.features.dense import DetectorFeatures
from tests.conftest import compose_eval


@pytest.mark.slow
def test_dedode_selection_gives_the_keypoints_of_kornias_dedode_detect(tmp_path):
    """Random DeDoDe-L weights in the official layout, one photo: semavoid's keypoints are kornia's, in order.

    56 x 112 is a multiple of both paddings (8 in semavoid, 14 in kornia), so both networks see the same pixels.
    kornia's ``detect`` returns ``(2 i + 1) / W - 1``; ``(k + 1) W / 2 - 0.5`` is pixel ``i`` (semavoid's convention).
    """
    import kornia.feature as KF

    torch.manual_seed(0)
    weights = tmp_path / "dedode_detector_L.pth"
    torch.save(build_detector({"name": "dedode_l"}).weights_target().state_dict(), weights)
    kornia_dedode = KF.DeDoDe(detector_model="L", descriptor_model="B", amp_dtype=torch.float32)
    kornia_dedode.detector.load_state_dict(torch.load(weights, weights_only=True))
    photo = np.ascontiguousarray(skdata.astronaut()[40:96, 180:292])  # (56, 112, 3): the face and helmet
    h, w = photo.shape[:2]
    k = 400
    method = DetectorFeatures({"name": "dedode_l", "weights": str(weights)}, {"name": "none"}, k, selection="dedode")
    ours = method.extract(photo)
    image = torch.from_numpy(photo).permute(2, 0, 1)[None].float() / 255
    kp, sc = kornia_dedode.detect(image, n=k)
    theirs = ((kp[0] + 1) * torch.tensor([w, h]) / 2 - 0.5).numpy()
    assert len(ours) == k and np.abs(ours.keypoints - theirs).max() < 1e-3
    assert np.allclose(ours.scores, sc[0].numpy(), rtol=1e-6, atol=0)
    nms = DetectorFeatures({"name": "dedode_l", "weights": str(weights)}, {"name": "none"}, k).extract(photo)
    assert not np.array_equal(nms.keypoints, ours.keypoints)  # the other choice is really another selection


def test_detector_features_selection_options_are_checked():
    with pytest.raises(ConfigError, match=r"selection must be one of \['nms', 'dedode'\]"):
        DetectorFeatures("demo-teacher", {"name": "none"}, 10, selection="kornia")
    with pytest.raises(ConfigError, match="selection=dedode takes no NMS"):
        DetectorFeatures("demo-teacher", {"name": "none"}, 10, selection="dedode", nms=3)
    dedode = DetectorFeatures("demo-teacher", {"name": "none"}, 10, selection="dedode")
    plain = DetectorFeatures("demo-teacher", {"name": "none"}, 10)
    assert (dedode.nms, plain.nms) == (0, 3)  # nms=None: none for dedode, the 3x3 default for nms
    assert dedode.identity()["selection"] == "dedode" and plain.identity()["selection"] == "nms"


def _write_voc_size(root) -> None:
    """One 500x375 VOC-layout image (VOC's usual size) with a person rectangle covering 6% of it."""
    (root / "JPEGImages").mkdir(parents=True)
    (root / "SegmentationClass").mkdir()
    labels = np.zeros((375, 500), np.uint8)
    labels[100:250, 200:275] = 15
    colours = voc_colormap()[labels]
    cv2.imwrite(str(root / "SegmentationClass" / "2008_000001.png"), cv2.cvtColor(colours, cv2.COLOR_RGB2BGR))
    photo = skdata.astronaut()[:375, :500]
    cv2.imwrite(str(root / "JPEGImages" / "2008_000001.jpg"), cv2.cvtColor(photo, cv2.COLOR_RGB2BGR))


def test_avoidance_at_20k_returns_k_points_with_dedode_selection_and_says_when_nms_does_not(tmp_path):
    _write_voc_size(tmp_path / "voc")
    over = [
        "+benchmark=avoidance",
        f"benchmark.root={tmp_path / 'voc'}",
        "benchmark.ks=[1000,20000]",
        "features=demo_teacher",
        "features.descriptor.name=none",
        "~features.descriptor.size",
    ]
    res = evaluate(compose_eval([*over, "features.selection=dedode"], str(tmp_path / "dedode")))["demo-teacher"]
    info = json.loads((tmp_path / "dedode" / "info.json").read_text())
    assert res["keypoints@1000"] == 1000 and res["keypoints@20000"] == 20000 and info["fewer_than_k"] == {}
    res = evaluate(compose_eval(over, str(tmp_path / "nms")))["demo-teacher"]  # the yaml's selection: nms
    info = json.loads((tmp_path / "nms" / "info.json").read_text())
    # measured: a 3x3 NMS leaves 4505 local maxima of the demo teacher on this photo
    assert res["keypoints@1000"] == 1000 and res["keypoints@20000"] < 20000
    assert info["fewer_than_k"] == {"20000": {"images": 1, "of": 1, "min_keypoints": int(res["keypoints@20000"])}}


def test_semavoid_detect_takes_selection(tmp_path):
    from hydra import compose, initialize_config_module

    from semavoid.cli.detect import detect

    photo = np.ascontiguousarray(skdata.astronaut()[:96, :128])
    (tmp_path / "in").mkdir()
    cv2.imwrite(str(tmp_path / "in" / "a.png"), cv2.cvtColor(photo, cv2.COLOR_RGB2BGR))
    base = ["detector=demo-teacher", f"input={tmp_path / 'in'}", "max_keypoints=5000"]
    with initialize_config_module("semavoid.conf", version_base="1.3"):
        dedode = compose("detect", [*base, f"output={tmp_path / 'd.h5'}", "selection=dedode"])
        nms = compose("detect", [*base, f"output={tmp_path / 'n.h5'}"])
        bad = compose("detect", [*base, f"output={tmp_path / 'b.h5'}", "selection=dedode", "nms=5"])
    detect(dedode)
    detect(nms)
    with h5py.File(tmp_path / "d.h5") as fd, h5py.File(tmp_path / "n.h5") as fn:
        kp_d, kp_n = fd["a.png"]["keypoints"][()], fn["a.png"]["keypoints"][()]
    expected = DetectorFeatures("demo-teacher", {"name": "none"}, 5000, selection="dedode").extract(photo)
    assert np.array_equal(kp_d, expected.keypoints) and len(kp_n) < 5000  # 3x3 NMS: too few local maxima
    with pytest.raises(ConfigError, match="takes no NMS"):
        detect(bad)
