"""Person re-identification probe: CMC ranking, the PRW layout, embedders, and the privacy benchmark with it."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch
from skimage import data as skdata

from semavoid.cli.evaluate import evaluate
from semavoid.errors import ConfigError, DataError, MissingResourceError
from semavoid.io.images import square_box
from semavoid.privacy.config import ReidConfig
from semavoid.privacy.prw import camera_of, read_prw
from semavoid.privacy.reid_probe import ReidProbe, prw_split
from semavoid.privacy.reid_ranking import ColorHistogram, ReidEmbedder, crop_box, rank_accuracy
from tests.conftest import compose_eval, has_extra
from tests.fixtures.eval import write_prw


@pytest.fixture(scope="module")
def prw(tmp_path_factory):
    root = tmp_path_factory.mktemp("PRW")
    return root, write_prw(root)


def test_rank_accuracy_follows_the_market_protocol():
    e = np.eye(3, dtype=np.float32)
    gallery = np.stack([e[0], e[1], 0.9 * e[0] + 0.1 * e[1], e[2]])
    gallery /= np.linalg.norm(gallery, axis=1, keepdims=True)
    g_ids, g_cams, g_frames = [1, 2, 1, 3], [2, 2, 1, 2], ["a", "b", "c", "d"]
    # q0: id 1 from camera 1 -> the same-camera gallery entry (row 2) is ignored, row 0 is first: rank 1
    # q1: id 2, looks like id 1 -> rows 2 and 0 (id 1) come first, its match row 1 is third
    # q2: no crop (NaN): a miss at every rank; q3: id 4 is not in the gallery: unrankable
    query = np.stack([e[0], (e[0] + 0.5 * e[1]) / np.linalg.norm(e[0] + 0.5 * e[1]), np.full(3, np.nan), e[2]])
    r = rank_accuracy(query, [1, 2, 3, 4], [1, 1, 1, 1], ["x", "y", "z", "w"], gallery, g_ids, g_cams, g_frames,
                      ranks=(1, 2, 3))  # fmt: skip
    assert r["queries"] == 3 and r["queries_unrankable"] == 1
    assert r["rank1"] == r["rank2"] == pytest.approx(100 / 3) and r["rank3"] == pytest.approx(200 / 3)
    assert r["mAP"] == pytest.approx(100 * (1 + 1 / 3 + 0) / 3)
    same_cam = rank_accuracy(query[:1], [1], [2], ["x"], gallery, g_ids, g_cams, g_frames, cross_camera=True)
    assert same_cam["rank1"] == 100.0  # camera 2 query: row 0 (camera 2) ignored, row 2 (camera 1) matches
    own_frame = rank_accuracy(query[:1], [1], [1], ["a"], gallery, g_ids, g_cams, g_frames, cross_camera=False)
    assert own_frame["rank1"] == 100.0  # its own frame "a" is ignored; row 2 is then nearest


def test_prw_layout_is_read_and_bad_layouts_are_explained(prw, tmp_path):
    root, counts = prw
    data = read_prw(root)
    assert len(data.queries) == counts["queries"] and len(data.gallery) == counts["gallery"]
    assert {b.pid for b in data.gallery} == {1, 2, 3} and camera_of("c2s1_000001.jpg") == 2
    assert len(data.boxes["c1s1_000001.jpg"]) == 4  # the unidentified person is a box (and mask), not in the gallery
    one = read_prw(root, max_frames=1, query_frames=1)
    assert {q.frame for q in one.queries} == {"c1s1_000001.jpg"} and len(one.gallery) == 3
    with pytest.raises(MissingResourceError, match="PRW layout"):
        read_prw(tmp_path)
    (tmp_path / "query_info.txt").write_text("1 2 3\n")
    with pytest.raises(DataError, match="expected 'id x y w h frame'"):
        read_prw(tmp_path)


def test_boxes_follow_the_square_crop():
    img = np.zeros((100, 200, 3), np.uint8)
    box, visible = square_box((90, 20, 130, 60), 100, 200, 50)
    assert box == (20.0, 10.0, 40.0, 30.0) and visible == 1.0
    assert square_box((0, 0, 20, 100), 100, 200, 50)[1] == 0.0  # cut away by the centre crop
    assert crop_box(img, (-5, -5, 3, 3)) is None and crop_box(img, (10, 10, 30, 50)).shape == (40, 20, 3)


def test_colour_histograms_reidentify_the_originals_and_not_a_grey_image(prw):
    root, _ = prw
    probe = ReidProbe(ReidConfig(backend="torch", model=None), read_prw(root))
    recs = prw_split(probe.prw, 2, 96, 0.5)
    assert sum(len(r["queries"]) for r in recs) == 6 and all(r["mask"].any() for r in recs)
    assert [r["boxes"].shape for r in recs] == [(4, 4), (4, 4)]  # PRW's own boxes, for the YOLO probe
    orig = probe.evaluate([r["image"] for r in recs], recs, "gt")
    assert orig["rank1"] == 100.0 and orig["queries"] == 6
    grey = probe.evaluate([np.full_like(r["image"], 128) for r in recs], recs, "gt")
    assert grey["rank1"] < 50.0  # every crop looks the same: ties break by gallery order
    h = ColorHistogram(stripes=2, bins=2)(torch.rand(3, 3, 8, 4))
    assert h.shape == (3, 16) and torch.allclose(h.view(3, 2, 8).sum(-1), torch.ones(3, 2))


def test_yolo_boxes_need_weights_and_unknown_settings_fail(prw):
    root, _ = prw
    with pytest.raises(ConfigError, match="yolo_weights"):
        ReidProbe(ReidConfig(backend="torch", model=None, boxes=["yolo"]), read_prw(root))
    with pytest.raises(ConfigError, match="gt and yolo"):
        ReidProbe(ReidConfig(backend="torch", model=None, boxes=["box"]), read_prw(root))
    with pytest.raises(ConfigError, match="torchreid' or 'torch'"):
        ReidEmbedder("osnet")
    with pytest.raises(ConfigError, match="model zoo"):
        ReidEmbedder("torchreid", "osnet_x1_0", "")


@pytest.mark.skipif(not has_extra("torchreid"), reason="torchreid not installed (tests/requirements-extras.txt)")
def test_torchreid_osnet_loads_a_checkpoint_and_embeds_crops(tmp_path, extras):
    from torchreid.reid.models import build_model

    torch.manual_seed(0)
    net = build_model("osnet_x1_0", num_classes=1, pretrained=False)  # random weights, torchreid's own layout
    torch.save({"state_dict": net.state_dict()}, tmp_path / "osnet.pth")
    emb = ReidEmbedder("torchreid", "osnet_x1_0", str(tmp_path / "osnet.pth"))
    crops = [skdata.astronaut()[:200, 150:260], skdata.coffee()[50:150, 100:150]]
    f = emb(crops)
    assert f.shape == (2, 512) and np.allclose(np.linalg.norm(f, axis=1), 1.0, atol=1e-5)
    with pytest.raises(MissingResourceError, match="not found"):
        ReidEmbedder("torchreid", "osnet_x1_0", str(tmp_path / "none.pth"))


class GreyAttack(torch.nn.Module):
    """An attack that recovers nothing: every reconstruction is mid-grey (128 once quantised)."""

    def forward(self, features):
        return torch.full((features.shape[0], 3, *features.shape[-2:]), 0.5)


def test_privacy_benchmark_with_the_reid_probe_on_prw(prw, tmp_path, monkeypatch):
    import semavoid.privacy.benchmark as benchmark

    root, _ = prw
    # a known answer for the inversion: the Rank-1 of grey frames, computed here with the benchmark's protocol
    monkeypatch.setattr(benchmark, "train_attack", lambda *args: GreyAttack())
    probe = ReidProbe(ReidConfig(backend="torch", model=None), read_prw(root, query_frames=2))
    recs = prw_split(probe.prw, 2, 64, 0.5)
    grey = probe.evaluate([np.full_like(r["image"], 128) for r in recs], recs, "gt")
    assert grey["queries"] == 6 and grey["rank1"] < 100.0  # unlike the originals: the check can tell them apart
    attack = tmp_path / "attack"
    attack.mkdir()
    for i, img in enumerate((skdata.astronaut(), skdata.coffee(), skdata.chelsea(), skdata.rocket())):
        for j in range(4):
            cv2.imwrite(str(attack / f"{i}_{j}.png"), np.ascontiguousarray(np.rot90(img, j)[..., ::-1]))
    over = [
        "+benchmark=privacy", "features=demo_teacher", "features.descriptor={name: patch, size: 3}",
        "benchmark.source=prw", f"benchmark.prw_root={root}", f"benchmark.attack_images={attack}",
        "benchmark.size=64", "benchmark.num_audit=2", "benchmark.steps=5", "benchmark.base_channels=8",
        "benchmark.depth=2", "benchmark.budgets={hkt: 0.05}", "benchmark.probes=[reid]",
        "benchmark.reid.backend=torch", "benchmark.reid.model=null",
    ]  # fmt: skip
    res = evaluate(compose_eval(over, str(tmp_path / "out")))
    m = res["demo-teacher"] if "demo-teacher" in res else next(iter(res.values()))
    assert m["reid_gt_rank1_original@hkt"] == 100.0 and m["reid_gt_queries_inversion@hkt"] == 6
    assert m["reid_gt_rank1_inversion@hkt"] == pytest.approx(grey["rank1"]) and "error_ratio@hkt" in m
    assert m["reid_gt_mAP_inversion@hkt"] == pytest.approx(grey["mAP"])
    report = next((tmp_path / "out").rglob("privacy_report.md")).read_text()
    assert "Re-identification" in report and "| hkt | gt |" in report
    with pytest.raises(ConfigError, match="source=prw"):
        evaluate(compose_eval(["+benchmark=privacy", "features=demo_teacher", "benchmark.probes=[reid]"],
                              str(tmp_path / "o2")))  # fmt: skip


def test_synthetic_prw_is_a_readable_prw_whose_people_can_be_reidentified(tmp_path):
    from semavoid.privacy.synthetic_prw import write_synthetic_prw

    counts = write_synthetic_prw(tmp_path, identities=4, frames_per_camera=4, size=64, attack_images=3)
    data = read_prw(tmp_path)
    assert len(data.queries) == counts["queries"] > 0 and len(data.gallery) == counts["gallery"]
    assert {camera_of(b.frame) for b in data.gallery} == {1, 2} and len(list((tmp_path / "attack").iterdir())) == 3
    probe = ReidProbe(ReidConfig(backend="torch", model=None), data)
    recs = prw_split(data, 8, 64, 0.5)
    orig = probe.evaluate([r["image"] for r in recs], recs, "gt")
    grey = probe.evaluate([np.full_like(r["image"], 128) for r in recs], recs, "gt")
    assert orig["rank1"] > grey["rank1"] and orig["queries"] > 0
    assert orig["queries"] + orig["queries_unrankable"] == counts["queries"]  # unrankable: never seen by camera 2


def test_full_frames_keep_every_query_and_budget_their_native_pixels(prw):
    from semavoid.eval.core.cache import FeatureCache
    from semavoid.features.base import Features
    from semavoid.privacy.benchmark import _samples
    from semavoid.privacy.sparse import HKT

    root, counts = prw
    data = read_prw(root)
    recs = prw_split(data, 0, 64, 0.5, full_frames=True)  # 0: every query frame
    assert sum(len(r["queries"]) for r in recs) == len(data.queries) == counts["queries"]
    assert recs[0]["image"].shape == (160, 240, 3) and recs[0]["mask"].shape == (160, 240)
    q, box = recs[0]["queries"][0]
    assert box == q.box  # in the frame's own pixels
    squared = prw_split(data, 0, 64, 0.5)
    assert squared[0]["image"].shape == (64, 64, 3)

    class Dense:  # a keypoint at every pixel, best first
        max_keypoints, uses_masks = 10**6, False

        def identity(self):
            return {"dense": 1}

        def __call__(self, image, record):
            h, w = image.shape[:2]
            kp = np.stack(np.meshgrid(np.arange(w), np.arange(h)), -1).reshape(-1, 2).astype(np.float32)
            n = len(kp)
            return Features(kp, np.linspace(1, 0, n, dtype=np.float32), np.zeros((1, n), np.float32))

    samples = _samples(FeatureCache(None, Dense()), recs[:1], HKT)
    assert len(samples[0].features) == round(HKT * 160 * 240) == 411
