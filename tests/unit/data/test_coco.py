"""COCO data: pycocotools masks, the filtered and cached index, the dataset and its DataModule."""

from __future__ import annotations

import contextlib
import io
import json
import logging
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from hydra.utils import instantiate
from pycocotools.coco import COCO
from torch.utils.data import DataLoader

from semavoid.config import check_target_kwargs
from semavoid.data import CocoDataset, build_coco_index, coco_datamodule
from semavoid.data.coco import CocoIndexCounts
from semavoid.errors import ConfigError, DataError, MissingResourceError
from semavoid.io.images import read_rgb
from semavoid.masks import CocoMaskSource
from tests.conftest import SHARED, compose_config
from tests.fixtures.coco import CATEGORIES, IMAGES, KEPT_PERSON, box, write_tiny_coco  # noqa: F401

ASTRONAUT = SHARED / "data" / "astronaut_person.json"


@pytest.fixture
def coco(tmp_path):
    return write_tiny_coco(tmp_path)


def reference_mask(ann: Path, image_id: int, cats: list[str], crowd: bool = True) -> np.ndarray:
    """The union of pycocotools' annToMask, straight from pycocotools."""
    with contextlib.redirect_stdout(io.StringIO()):
        c = COCO(str(ann))
    cat_ids = c.getCatIds(catNms=cats)
    im = c.imgs[image_id]
    out = np.zeros((im["height"], im["width"]), bool)
    for a in c.loadAnns(c.getAnnIds(imgIds=[image_id], catIds=cat_ids)):
        if crowd or not a["iscrowd"]:
            out |= c.annToMask(a).astype(bool)
    return out


def resized_center(mask: np.ndarray, size: int) -> np.ndarray:
    h, w = mask.shape
    nh, nw = max(size, round(h * size / min(h, w))), max(size, round(w * size / min(h, w)))
    m = cv2.resize(mask.astype(np.uint8), (nw, nh), interpolation=cv2.INTER_NEAREST_EXACT).astype(bool)
    y0, x0 = (nh - size) // 2, (nw - size) // 2
    return m[y0 : y0 + size, x0 : x0 + size]


def test_masks_equal_the_union_of_pycocotools_ann_to_mask(coco):
    _, ann = coco
    for cats in (["person"], ["car", "bus"], ["dog"], ["person", "car", "bus", "dog"]):
        src = CocoMaskSource(ann, cats)
        for rec in src.records():
            got = src(rec)
            assert got.dtype == bool and got.shape == (rec["height"], rec["width"])
            assert np.array_equal(got, reference_mask(ann, rec["image_id"], cats)), (cats, rec["name"])
    src = CocoMaskSource(ann, ["person"])
    recs = {r["name"]: r for r in src.records()}
    assert [r["name"] for r in src.records()] == list(IMAGES) and recs["b.png"]["height"] == 48
    assert np.array_equal(src(recs["b.png"]), box(48, 36, 5, 30, 4, 20))  # uncompressed RLE
    assert np.array_equal(src(recs["c.jpg"]), box(40, 40, 10, 35, 2, 12))  # compressed RLE
    assert not src(recs["a.jpg"])[20:29, 34:39].any()  # the dog's pixels
    assert not src(recs["f.jpg"]).any()
    assert src.class_fraction(recs["e.jpg"]["image_id"]) == pytest.approx(4 / 2500)
    assert src.class_fraction(recs["b.png"]["image_id"]) == pytest.approx(25 * 16 / (48 * 36))
    dilated = CocoMaskSource(ann, ["person"], dilate=2)(recs["b.png"])
    assert dilated.sum() > src(recs["b.png"]).sum() and not (src(recs["b.png"]) & ~dilated).any()


def test_names_and_crowds(coco):
    _, ann = coco
    src = CocoMaskSource(ann, "person")
    assert src.class_names == ("person", "car", "bus", "dog") and src.avoid == ("person",)
    with pytest.raises(ConfigError, match=r"valid: \['person', 'car', 'bus', 'dog'\]"):
        CocoMaskSource(ann, ["person", "pedestrian"])
    crowd = {"image_id": 4, "height": 32, "width": 48, "name": "d.png"}
    assert np.array_equal(src(crowd), box(32, 48, 0, 16, 20, 48))
    no_crowd = CocoMaskSource(ann, ["person"], include_crowd=False)
    assert not no_crowd(crowd).any() and no_crowd.class_fraction(4) == 0.0
    assert not CocoMaskSource(ann, [])(crowd).any()
    with pytest.raises(DataError, match="says"):
        src({"image_id": 4, "height": 31, "width": 48, "name": "d.png"})


def test_bad_annotation_files(tmp_path):
    with pytest.raises(MissingResourceError, match=r"nope\.json.*instances_train2017\.json"):
        CocoMaskSource(tmp_path / "nope.json", ["person"])
    for text in ('{"images": [], "categories": []}', "[1, 2]", "not json {"):
        (tmp_path / "bad.json").write_text(text)
        with pytest.raises(DataError, match="not a COCO instances file"):
            CocoMaskSource(tmp_path / "bad.json", ["person"])


def test_index_filters_by_fraction(coco, tmp_path):
    _, ann = coco
    src = CocoMaskSource(ann, ["person"])
    assert [r["name"] for r in build_coco_index(src)] == KEPT_PERSON
    assert [r["name"] for r in build_coco_index(src, 0.0)] == [n for n in IMAGES if n != "f.jpg"]  # any person
    assert len(build_coco_index(CocoMaskSource(ann, []), 0.0)) == len(IMAGES)  # nothing to avoid: every image
    assert len(build_coco_index(src, 1.0)) == 0
    no_crowd = CocoMaskSource(ann, ["person"], include_crowd=False)
    assert [r["name"] for r in build_coco_index(no_crowd)] == [n for n in KEPT_PERSON if n != "d.png"]
    assert [r["name"] for r in build_coco_index(CocoMaskSource(ann, ["car", "bus"]))] == ["b.png", "c.jpg", "f.jpg"]
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ConfigError, match="min_fraction"):
            build_coco_index(src, bad)


def test_index_cache_is_reused_and_rebuilt_when_stale(coco, tmp_path, monkeypatch):
    _, ann = coco
    calls = []
    has_instance = CocoMaskSource.has_instance  # called once per image by every build
    monkeypatch.setattr(CocoMaskSource, "has_instance", lambda self, i: calls.append(i) or has_instance(self, i))
    src = CocoMaskSource(ann, ["person"])
    first = build_coco_index(src)
    (cache,) = ann.parent.glob("instances_tiny.semavoid-index-*.json")
    assert len(calls) == len(IMAGES) and json.loads(cache.read_text())["key"]["avoid"] == ["person"]
    mtime = cache.stat().st_mtime_ns
    assert build_coco_index(CocoMaskSource(ann, ["person"])) == first
    assert len(calls) == len(IMAGES) and cache.stat().st_mtime_ns == mtime  # read, not recomputed
    build_coco_index(src, 0.5)  # another threshold: its own index
    assert len(calls) == 2 * len(IMAGES) and len(list(ann.parent.glob("*.semavoid-index-*"))) == 2
    data = json.loads(ann.read_text())
    data["annotations"] = [a for a in data["annotations"] if a["image_id"] != 1]  # a.jpg loses its people
    ann.write_text(json.dumps(data))
    rebuilt = build_coco_index(CocoMaskSource(ann, ["person"]))
    assert len(calls) == 3 * len(IMAGES) and [r["name"] for r in rebuilt] == KEPT_PERSON[1:]
    cache.write_text("{half a fi")  # an interrupted write by some other tool: rebuilt, not a crash
    assert build_coco_index(CocoMaskSource(ann, ["person"])) == rebuilt and len(calls) == 4 * len(IMAGES)
    elsewhere = tmp_path / "cache"
    assert build_coco_index(src, cache_dir=elsewhere) == first  # src was loaded before the edit: its own key
    assert build_coco_index(CocoMaskSource(ann, ["person"]), cache_dir=elsewhere) == rebuilt
    assert len(list(elsewhere.glob("instances_tiny.semavoid-index-*.json"))) == 1  # same settings, one file
    assert not list(ann.parent.glob(".*.tmp")) and not list(elsewhere.glob(".*.tmp"))


def test_index_counts_images_with_an_instance_and_those_kept(coco, tmp_path, caplog):
    _, ann = coco
    src = CocoMaskSource(ann, ["person"])
    with caplog.at_level(logging.INFO, logger="semavoid.data.coco"):
        records, counts = build_coco_index(src, 0.01, return_counts=True)
    # 8 images; f.jpg has no person; e.jpg's person is 0.16% of it
    assert counts == CocoIndexCounts(images=8, with_instance=7, kept=6, min_fraction=0.01)
    assert [r["name"] for r in records] == KEPT_PERSON
    assert "8 images, 7 with an instance, 6 kept with >= 1% of their pixels" in caplog.text
    (cache,) = ann.parent.glob("instances_tiny.semavoid-index-*.json")
    assert json.loads(cache.read_text())["counts"] == counts._asdict()
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="semavoid.data.coco"):
        assert build_coco_index(CocoMaskSource(ann, ["person"]), 0.01, return_counts=True) == (records, counts)
    assert "7 with an instance, 6 kept" in caplog.text and "from cache" in caplog.text
    at_zero = build_coco_index(src, 0.0, return_counts=True)[1]  # the paper's count: images with any person
    assert at_zero == CocoIndexCounts(8, 7, 7, 0.0)
    no_crowd = CocoMaskSource(ann, ["person"], include_crowd=False)  # d.png's only person is a crowd
    assert build_coco_index(no_crowd, 0.01, return_counts=True)[1] == CocoIndexCounts(8, 6, 5, 0.01)
    cars = build_coco_index(CocoMaskSource(ann, ["car", "bus"]), cache_dir=tmp_path / "c", return_counts=True)[1]
    assert cars == CocoIndexCounts(8, 3, 3, 0.01)


def test_index_cache_falls_back_when_the_annotation_folder_is_read_only(coco, tmp_path, monkeypatch):
    import semavoid.data.coco as coco_data

    _, ann = coco
    write = coco_data._write_cache
    monkeypatch.setattr(coco_data, "_write_cache", lambda p, *a: p.parent != ann.parent and write(p, *a))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    src = CocoMaskSource(ann, ["person"])
    assert [r["name"] for r in build_coco_index(src)] == KEPT_PERSON
    assert not list(ann.parent.glob("*.semavoid-index-*"))
    (cache,) = (tmp_path / "xdg" / "semavoid" / "coco_index").glob("instances_tiny.semavoid-index-*.json")
    monkeypatch.setattr(CocoMaskSource, "has_instance", lambda self, i: pytest.fail("recomputed"))
    assert [r["name"] for r in build_coco_index(src)] == KEPT_PERSON


def test_dataset_items_are_square_crops_with_exact_masks(coco):
    images, ann = coco
    src = CocoMaskSource(ann, ["person"])
    index = build_coco_index(src)
    ds = CocoDataset(images, src, index, size=32, train=False)
    for i, rec in enumerate(index[:4]):
        item = ds[i]
        assert item["name"] == rec["name"]
        assert item["image"].shape == (3, 32, 32) and item["image"].dtype == torch.float32
        assert item["mask"].shape == (32, 32) and item["mask"].dtype == torch.bool
        assert item["image"].min() >= 0 and item["image"].max() <= 1
        ref = resized_center(reference_mask(ann, rec["image_id"], ["person"]), 32)
        assert np.array_equal(item["mask"].numpy(), ref), rec["name"]
    assert torch.equal(ds[0]["image"], ds[0]["image"])  # center crops are deterministic
    train = CocoDataset(images, src, index, size=24, train=True)
    full = cv2.resize(src(index[0]).astype(np.uint8), (32, 24), interpolation=cv2.INTER_NEAREST_EXACT)
    crop = train[0]["mask"].numpy()  # a 24x24 window of the 24x32 resized mask
    assert any(np.array_equal(crop, full[:, x : x + 24].astype(bool)) for x in range(9))
    with pytest.raises(ConfigError, match="multiple of 8"):
        CocoDataset(images, src, index, size=30)
    with pytest.raises(MissingResourceError, match="data.root=/path/to/train2017"):
        CocoDataset(images.parent / "train2017", src, index)
    with pytest.raises(DataError, match="min_fraction"):
        CocoDataset(images, src, [])


def test_read_rgb_converts_gray_and_16_bit_rgba(tmp_path):
    gray = np.arange(12, dtype=np.uint8).reshape(3, 4) * 20
    cv2.imwrite(str(tmp_path / "g.png"), gray)
    assert np.array_equal(read_rgb(tmp_path / "g.png"), np.repeat(gray[..., None], 3, axis=2))
    bgra = np.zeros((2, 2, 4), np.uint16)
    bgra[..., 0], bgra[..., 2], bgra[..., 3] = 65535, 257 * 10, 65535  # blue, a little red, opaque
    cv2.imwrite(str(tmp_path / "c.png"), bgra)
    rgb = read_rgb(tmp_path / "c.png")
    assert rgb.dtype == np.uint8 and rgb.shape == (2, 2, 3) and rgb[0, 0].tolist() == [10, 0, 255]
    assert read_rgb(tmp_path / "missing.png") is None


def test_unreadable_images_are_skipped_and_counted(coco):
    images, ann = coco
    src = CocoMaskSource(ann, ["person"])
    index = build_coco_index(src)
    ds = CocoDataset(images, src, index, size=16, train=False)
    names = [ds[i]["name"] for i in range(len(ds))]
    # corrupt.jpg and empty.jpg are the last two: both fall through to the first image
    assert names == ["a.jpg", "b.png", "c.jpg", "d.png", "a.jpg", "a.jpg"]
    assert ds.skipped == ["corrupt.jpg", "empty.jpg"]
    ds = CocoDataset(images, src, index, size=16, train=True)
    batch = next(iter(DataLoader(ds, batch_size=6, num_workers=0)))
    assert batch["image"].shape == (6, 3, 16, 16) and batch["mask"].shape == (6, 16, 16)
    assert sorted(ds.skipped) == ["corrupt.jpg", "empty.jpg"]
    with pytest.raises(DataError, match="none of the 2 images"):
        CocoDataset(images, src, index[-2:], size=16)[0]


def test_datamodule_and_config(coco, tmp_path):
    images, ann = coco
    paths = [f"data.root={images}", f"data.annotations={ann}", f"data.val_root={images}", f"data.val_annotations={ann}"]
    cfg = compose_config(["data=coco", *paths, "data.size=16", "data.batch_size=2", "data.num_workers=0"], tmp_path)
    check_target_kwargs("data", cfg.data)
    assert cfg.data.min_fraction == 0.01 and list(cfg.data.avoid) == ["person"] and cfg.data.num_test is None
    dm = instantiate(cfg.data)
    batch = next(iter(dm.train_dataloader()))
    assert batch["image"].shape == (2, 3, 16, 16) and batch["mask"].dtype == torch.bool and dm.avoid == ("person",)
    assert len(dm.val_set) == len(KEPT_PERSON) and dm.test_dataloader().dataset is dm.val_set
    dm = coco_datamodule(images, ann, images, ann, avoid=["car"], size=16, batch_size=2, num_workers=0, num_test=1)
    assert len(dm.train_set) == 2 and [dm.test_set[0]["name"]] == ["b.png"] and len(dm.test_set) == 1
    with pytest.raises(MissingResourceError, match="val2017"):
        coco_datamodule(images, ann, tmp_path / "val2017", ann, num_workers=0)


def test_real_astronaut_annotation(tmp_path):
    if not ASTRONAUT.is_file():
        pytest.skip(f"{ASTRONAUT} is missing")
    src = CocoMaskSource(ASTRONAUT, ["person"])
    (rec,) = src.records()
    mask = src(rec)
    assert rec["name"] == "astronaut.png" and mask.shape == (512, 512)
    assert np.array_equal(mask, reference_mask(ASTRONAUT, rec["image_id"], ["person"]))
    assert 0.40 <= mask.mean() <= 0.50 and src.class_fraction(rec["image_id"]) == pytest.approx(mask.mean())
    skimage_data = pytest.importorskip("skimage.data")
    cv2.imwrite(str(tmp_path / "astronaut.png"), cv2.cvtColor(skimage_data.astronaut(), cv2.COLOR_RGB2BGR))
    item = CocoDataset(tmp_path, src, [rec], size=256, train=False)[0]
    assert abs(item["mask"].float().mean().item() - mask.mean()) < 0.05
    assert abs(item["image"].mean().item() - skimage_data.astronaut().mean() / 255) < 0.01


def test_keep_only_drops_the_json_and_keeps_the_same_masks(coco):
    images, ann = coco
    src = CocoMaskSource(ann, ["person"])
    records = {r["image_id"]: r for r in src.records()}
    before = {i: src(r) for i, r in records.items()}
    fractions = {i: src.class_fraction(i) for i in records}
    src.keep_only(records)
    assert src.coco is None
    for i, r in records.items():
        assert np.array_equal(src(r), before[i]) and src.class_fraction(i) == fractions[i]
    with pytest.raises(DataError):
        src.records()
    with pytest.raises(DataError, match="keep_only"):
        src.has_instance(1)


def test_a_missing_image_file_is_skipped_and_counted(coco):
    images, ann = coco
    (images / "a.jpg").unlink()
    src = CocoMaskSource(ann, ["person"])
    ds = CocoDataset(images, src, build_coco_index(src, 0.01, cache_dir=images.parent), size=32, train=False)
    names = [ds[i]["name"] for i in range(len(ds))]
    assert "a.jpg" in ds.skipped and "a.jpg" not in names
