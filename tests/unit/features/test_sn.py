"""The +SN baseline: what identifies a mask source in the feature cache, filter (the paper) vs refill, the presets."""

from __future__ import annotations

import json
import os

import h5py
import numpy as np
import pytest
import torch
from skimage import data as skdata

from semavoid.errors import ConfigError
from semavoid.eval.core.cache import FeatureCache
from semavoid.features import GroundTruthMasker, SemanticFilter, build_features
from semavoid.features.h5 import read_features, write_features
from semavoid.masks import CocoMaskSource, FolderMaskSource, LiteSegNet, SegNetMaskSource, SyntheticMaskSource
from semavoid.masks.base import on_mask
from semavoid.pipelines.evaluate import _extractor
from tests.conftest import compose_eval, has_extra

LABELS = ("background", "person", "car")
SYNTH = ["+benchmark=avoidance", "benchmark.source=synthetic", "benchmark.num_images=4", "benchmark.ks=[16]"]


def _image() -> np.ndarray:
    return skdata.astronaut()[::4, ::4].copy()  # (128,128,3): textured everywhere, fast for SIFT


def _sift(k: int = 60):
    return build_features({"name": "sift", "max_keypoints": k})


def _weights(path, seed: int) -> str:
    torch.manual_seed(seed)
    torch.save(LiteSegNet(len(LABELS)).state_dict(), path)
    return str(path)


def _sn_identity(source) -> dict:
    return SemanticFilter(_sift(), source).identity()["semantic_filter"]


def test_a_segnet_with_other_weights_is_not_served_stale_features(tmp_path):
    a, b = _weights(tmp_path / "a.pth", 0), _weights(tmp_path / "b.pth", 1)
    seg_a = SegNetMaskSource(["person"], labels=LABELS, weights=a)
    assert _sn_identity(seg_a) == _sn_identity(SegNetMaskSource(["person"], labels=LABELS, weights=a))
    seg_b = SegNetMaskSource(["person"], labels=LABELS, weights=b)
    assert _sn_identity(seg_a) != _sn_identity(seg_b)
    image, path = _image(), tmp_path / "features.h5"
    with FeatureCache(path, SemanticFilter(_sift(), seg_a)) as cache:
        cache.get("x.png", lambda: image)
    with FeatureCache(path, SemanticFilter(_sift(), seg_a)) as cache:
        cache.get("x.png", lambda: image)
        assert (cache.extracted, cache.reused) == (0, 1)
    # the same file, another segmentation network: its masks differ, so its features may not be reused
    with pytest.raises(ConfigError, match="other settings"), FeatureCache(path, SemanticFilter(_sift(), seg_b)) as c:
        c.get("x.png", lambda: image)
    with FeatureCache(path, SemanticFilter(_sift(), seg_b), mode="overwrite") as cache:
        cache.get("x.png", lambda: image)
        assert (cache.extracted, cache.reused) == (1, 0)


def test_a_segnet_identity_covers_its_class_mapping_and_back_end_settings(tmp_path):
    w = _weights(tmp_path / "a.pth", 0)
    base = _sn_identity(SegNetMaskSource(["person"], labels=LABELS, weights=w))
    # the same weights with "person" read from another channel: other masks
    assert base != _sn_identity(SegNetMaskSource(["person"], labels=("background", "car", "person"), weights=w))
    assert base != _sn_identity(SegNetMaskSource(["person"], labels=LABELS, weights=w, dilate=2))
    assert base != _sn_identity(SegNetMaskSource(["person", "car"], labels=LABELS, weights=w))
    json.dumps(base)  # stored in the features file as JSON


def test_a_coco_annotation_file_edited_in_place_is_a_new_mask_source(tmp_path):
    ann = tmp_path / "instances.json"
    seg = [[2.0, 2.0, 20.0, 2.0, 20.0, 20.0, 2.0, 20.0]]
    data = {
        "images": [{"id": 1, "file_name": "a.jpg", "height": 32, "width": 32}],
        "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "segmentation": seg, "iscrowd": 0}],
        "categories": [{"id": 1, "name": "person"}, {"id": 2, "name": "car"}],
    }
    ann.write_text(json.dumps(data))
    before = _sn_identity(CocoMaskSource(ann, ["person"]))
    assert before == _sn_identity(CocoMaskSource(ann, ["person"]))
    assert before != _sn_identity(CocoMaskSource(ann, ["person"], include_crowd=False))
    data["annotations"][0]["segmentation"] = [[2.0, 2.0, 30.0, 2.0, 30.0, 30.0, 2.0, 30.0]]  # a corrected polygon
    ann.write_text(json.dumps(data))
    st = ann.stat()
    os.utime(ann, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))  # a later edit, whatever the clock's grain
    assert before != _sn_identity(CocoMaskSource(ann, ["person"]))


def test_folder_and_synthetic_identities_cover_their_mapping_and_root(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    base = _sn_identity(FolderMaskSource(tmp_path / "a", {"person": 15}, ["person"]))
    assert base != _sn_identity(FolderMaskSource(tmp_path / "a", {"person": 255}, ["person"]))
    assert base != _sn_identity(FolderMaskSource(tmp_path / "b", {"person": 15}, ["person"]))
    assert _sn_identity(SyntheticMaskSource(["person"])) != _sn_identity(SyntheticMaskSource(["car"]))


def test_background_subtraction_identity_covers_its_settings_and_frames():
    from semavoid.masks import BackgroundMaskSource

    rng = np.random.default_rng(0)
    frames = rng.integers(0, 255, (3, 24, 24, 3), dtype=np.uint8)
    base = _sn_identity(BackgroundMaskSource(frames))
    assert base == _sn_identity(BackgroundMaskSource(frames.copy()))
    assert base != _sn_identity(BackgroundMaskSource(frames, threshold=10.0))
    assert base != _sn_identity(BackgroundMaskSource(frames, method="mog2"))
    assert base != _sn_identity(BackgroundMaskSource(255 - frames))


def _mask_on_the_best(k: int) -> tuple[np.ndarray, np.ndarray]:
    """The image and a mask over a disc around the plain method's best keypoint."""
    image = _image()
    x, y = np.rint(_sift(k).extract(image).keypoints[0]).astype(int)
    yy, xx = np.mgrid[: image.shape[0], : image.shape[1]]
    return image, (yy - y) ** 2 + (xx - x) ** 2 <= 20**2


def test_filter_drops_the_top_k_on_the_mask_refill_keeps_the_budget(tmp_path):
    k = 60
    image, mask = _mask_on_the_best(k)
    record = {"name": "x", "mask": mask}
    plain = _sift(k).extract(image)
    assert len(plain) == k and on_mask(plain.keypoints, mask).sum() >= 1
    filtered = SemanticFilter(_sift(k), GroundTruthMasker(), mode="filter")(image, record)
    keep = ~on_mask(plain.keypoints, mask)
    assert len(filtered) == keep.sum() < k and not on_mask(filtered.keypoints, mask).any()
    # exactly the plain top-k without those on the mask: detect first, then filter, as the paper's +SN
    assert np.array_equal(filtered.keypoints, plain.keypoints[keep])
    assert np.array_equal(filtered.descriptors, plain.descriptors[:, keep])
    refilled = SemanticFilter(_sift(k), GroundTruthMasker(), mode="refill")(image, record)
    assert len(refilled) == k and not on_mask(refilled.keypoints, mask).any()
    default = SemanticFilter(_sift(k), GroundTruthMasker())
    assert default.mode == "filter" and np.array_equal(default(image, record).keypoints, filtered.keypoints)
    # a smaller budget of the filtered features is the plain top-k' less those on the mask (the paper's LKT vs HKT),
    # also after a round trip through the hloc-layout file
    small = k // 2
    with h5py.File(tmp_path / "f.h5", "w") as f:
        write_features(f, "x", filtered, (image.shape[1], image.shape[0]))
        stored = read_features(f["x"])
    for feats in (filtered, stored):
        top = feats.top(small)
        expect = plain.top(small).keypoints[~on_mask(plain.top(small).keypoints, mask)]
        assert np.array_equal(top.keypoints, expect) and len(top) < small
    by_mode = [SemanticFilter(_sift(k), GroundTruthMasker(), mode=m).identity() for m in ("filter", "refill")]
    assert by_mode[0] != by_mode[1] and by_mode[0]["semantic_filter"]["mode"] == "filter"


def test_filter_on_a_dense_detector_drops_what_refill_replaces():
    image = skdata.astronaut()[::4, ::4].copy()
    spec = {"name": "detector", "detector": {"name": "tiny_cnn", "weights": "demo-teacher"}, "max_keypoints": 200}
    method = build_features(spec)
    mask = np.zeros(image.shape[:2], bool)
    mask[25:100, 25:100] = True
    filtered = SemanticFilter(method, GroundTruthMasker(), mode="filter")(image, {"name": "x", "mask": mask})
    refilled = SemanticFilter(method, GroundTruthMasker(), mode="refill")(image, {"name": "x", "mask": mask})
    assert 0 < len(filtered) < 200 == len(refilled)
    assert not on_mask(filtered.keypoints, mask).any() and not on_mask(refilled.keypoints, mask).any()


def test_unknown_mode_fails_with_the_valid_ones(tmp_path):
    with pytest.raises(ConfigError, match=r"mode must be one of \['filter', 'refill'\], got 'drop'"):
        SemanticFilter(_sift(), GroundTruthMasker(), mode="drop")
    cfg = compose_eval([*SYNTH, "features=sift", "sn=true", "semantic_filter.mode=drop"], str(tmp_path))
    with pytest.raises(ConfigError, match=r"one of \['filter', 'refill'\]"):
        _extractor(cfg.features, True, cfg)


def test_eval_default_is_the_oracle_with_the_papers_filter(tmp_path):
    cfg = compose_eval([*SYNTH, "features=sift", "sn=true"], str(tmp_path))
    assert cfg.semantic_filter.masks == "gt" and cfg.semantic_filter.mode == "filter"
    ex = _extractor(cfg.features, True, cfg)
    assert ex.mode == "filter" and isinstance(ex.masker, GroundTruthMasker)
    cfg = compose_eval([*SYNTH, "features=sift", "sn=true", "semantic_filter.mode=refill"], str(tmp_path))
    assert _extractor(cfg.features, True, cfg).mode == "refill"
    cfg = compose_eval([*SYNTH, "features=sift", "sn=true", "semantic_filter.dilate=3", "+semantic_filter.mod=x"],
                       str(tmp_path))  # fmt: skip
    with pytest.raises(ConfigError, match=r"unknown semantic_filter option\(s\) \['mod'\]"):
        _extractor(cfg.features, True, cfg)


def test_the_papers_sn_preset_is_yolov8_seg_on_people_and_asks_for_its_weights(tmp_path):
    cfg = compose_eval([*SYNTH, "features=sift", "sn=true", "semantic_filter=paper"], str(tmp_path))
    sf = cfg.semantic_filter
    assert sf.mode == "filter" and sf.masks._target_ == "semavoid.masks.SegNetMaskSource"
    assert sf.masks.backend == "ultralytics" and list(sf.masks.avoid) == ["person"]
    with pytest.raises(ConfigError, match=r"semantic_filter.masks.model=.*yolov8x-seg.pt"):
        _extractor(cfg.features, True, cfg)
    over = [*SYNTH, "features=sift", "sn=true", "semantic_filter=paper", "semantic_filter.masks.model=x.pt",
            "semantic_filter.dilate=2"]  # fmt: skip
    with pytest.raises(ConfigError, match="dilate of the mask source"):
        _extractor(cfg.features, True, compose_eval(over, str(tmp_path)))


yolo = pytest.mark.skipif(
    not has_extra("ultralytics"), reason="ultralytics not installed (see requirements-extras.txt)"
)


@pytest.mark.slow
@yolo
@pytest.mark.usefixtures("extras")
def test_yolo_identity_covers_weights_confidence_and_the_papers_preset_builds_it(tmp_path):
    def seg(seed: int, confidence: float = 1e-4) -> SegNetMaskSource:
        torch.manual_seed(seed)  # an untrained YOLOv8n-seg: its random weights stand for a weight file
        return SegNetMaskSource(
            ["person"], backend="ultralytics", model="yolov8n-seg.yaml", confidence=confidence, cpu_nms_fallback=True
        )

    first = seg(0)
    a = _sn_identity(first)
    image = skdata.astronaut()[:96, :128].copy()
    first({"name": "a", "height": 96, "width": 128, "image": image})  # the identity does not change once it has run
    assert _sn_identity(first) == a
    assert a["masker"]["model"] == "yolov8n-seg.yaml" and a["masker"]["classes"] == {"person": 0}
    assert a == _sn_identity(seg(0))
    assert a != _sn_identity(seg(1))  # other weights
    assert a != _sn_identity(seg(0, confidence=0.5))
    over = [*SYNTH, "features=sift", "sn=true", "semantic_filter=paper", "semantic_filter.masks.model=yolov8n-seg.yaml",
            "semantic_filter.masks.cpu_nms_fallback=true"]  # fmt: skip
    cfg = compose_eval(over, str(tmp_path))
    ex = _extractor(cfg.features, True, cfg)
    assert isinstance(ex.masker, SegNetMaskSource) and ex.masker.backend == "ultralytics" and ex.mode == "filter"


@pytest.mark.slow  # two tiny avoidance runs: about 10 s on 2 CPU cores
def test_a_table_made_with_the_gt_masker_labels_the_oracle_and_a_mask_source_does_not(tmp_path):
    import cv2

    from semavoid.cli.evaluate import evaluate

    res = evaluate(compose_eval([*SYNTH, "compare=[sift,sift+SN]"], str(tmp_path / "gt")))
    assert list(res) == ["SIFT", "SIFT+SN(oracle)"] and res["SIFT+SN(oracle)"]["method"] == "SIFT+SN(oracle)"
    assert "| SIFT+SN(oracle) |" in (tmp_path / "gt" / "comparison.md").read_text()
    assert (tmp_path / "gt" / "SIFT+SN(oracle)" / "results.json").is_file()
    masks = tmp_path / "masks"  # a segmentation network's masks, written offline: not an oracle
    masks.mkdir()
    for i in range(4):
        cv2.imwrite(str(masks / f"test_{i:06d}.png"), np.pad(np.full((32, 32), 255, np.uint8), 48))
    source = f"{{_target_: semavoid.masks.FolderMaskSource, root: {masks}, classes: {{person: 255}}, avoid: [person]}}"
    over = [*SYNTH, "compare=[sift,sift+SN]", f"semantic_filter.masks={source}"]
    assert list(evaluate(compose_eval(over, str(tmp_path / "folder")))) == ["SIFT", "SIFT+SN"]
