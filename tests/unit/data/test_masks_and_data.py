import cv2
import numpy as np
import pytest
import torch

from semavoid.data import CLASSES, SceneConfig, render_scene, synthetic_datamodule
from semavoid.errors import ConfigError, DataError
from semavoid.masks import FolderMaskSource, SyntheticMaskSource, dilate_mask


def test_scenes_are_deterministic_and_splits_differ():
    a, la = render_scene((0, 0, 5))
    b, lb = render_scene((0, 0, 5))
    c, _ = render_scene((0, 1, 5))
    assert np.array_equal(a, b) and np.array_equal(la, lb) and not np.array_equal(a, c)
    assert a.shape == (128, 128, 3) and a.dtype == np.float32 and a.min() >= 0 and a.max() <= 1


def test_both_classes_appear_with_exact_labels():
    seen = set()
    for i in range(20):
        _, labels = render_scene((0, 0, i))
        seen |= set(np.unique(labels).tolist())
    assert seen == {0, 1, 2}


def test_synthetic_mask_source_selects_classes_and_validates_names():
    _, labels = render_scene((1, 0, 0), SceneConfig(objects=(4, 4)))
    rec = {"labels": labels, "height": 128, "width": 128}
    person = SyntheticMaskSource(["person"])(rec)
    car = SyntheticMaskSource(["car"])(rec)
    both = SyntheticMaskSource(["person", "car"])(rec)
    assert np.array_equal(person, labels == 1) and np.array_equal(car, labels == 2)
    assert np.array_equal(both, labels > 0)
    assert not SyntheticMaskSource([])(rec).any()
    with pytest.raises(ConfigError, match=r"valid: \['person', 'car'\]"):
        SyntheticMaskSource(["pedestrian"])


def test_dilation_grows_by_the_margin():
    m = np.zeros((11, 11), bool)
    m[5, 5] = True
    d = dilate_mask(m, 2)
    assert d.sum() == 13 and d[5, 3] and not d[5, 2]


def test_folder_mask_source(tmp_path):
    lab = np.zeros((6, 8), np.uint8)
    lab[1:3, 1:3] = 15
    lab[4:, 4:] = 7
    cv2.imwrite(str(tmp_path / "img_1.png"), lab)
    src = FolderMaskSource(tmp_path, {"person": 15, "car": 7}, avoid=["person"])
    m = src({"name": "photos/img_1.jpg", "height": 6, "width": 8})
    assert m.sum() == 4 and m[1, 1]
    with pytest.raises(DataError, match="missing or unreadable"):
        src({"name": "other.jpg", "height": 6, "width": 8})
    with pytest.raises(DataError, match="is \\(6, 8\\)"):
        src({"name": "img_1.jpg", "height": 5, "width": 8})
    with pytest.raises(ConfigError, match="valid"):
        FolderMaskSource(tmp_path, {"person": 15}, avoid=["dog"])


def test_datamodule_batches_follow_the_contract():
    dm = synthetic_datamodule(avoid=["car"], size=32, num_train=8, num_val=4, num_test=4, batch_size=4)
    batch = next(iter(dm.train_dataloader()))
    assert batch["image"].shape == (4, 3, 32, 32) and batch["image"].dtype == torch.float32
    assert batch["mask"].shape == (4, 32, 32) and batch["mask"].dtype == torch.bool
    assert len(batch["name"]) == 4 and dm.avoid == ("car",)
    v1 = next(iter(dm.val_dataloader()))["image"]
    v2 = next(iter(dm.val_dataloader()))["image"]
    assert torch.equal(v1, v2)  # validation batches are the same at every validation
    assert set(CLASSES) == {"person", "car"}


def test_batch_dilation_on_device_matches_the_mask_source_dilation():
    m = np.zeros((2, 15, 15), bool)
    m[0, 7, 7] = True
    m[1, 2:5, 9:13] = True
    got = dilate_mask(torch.from_numpy(m), 3).numpy()
    assert all(np.array_equal(got[i], dilate_mask(m[i], 3)) for i in range(2))


def test_batch_augment_flips_image_and_mask_together():
    from semavoid.data.augment import BatchAugment

    image = torch.rand(4, 3, 8, 10)
    mask = torch.zeros(4, 8, 10, dtype=torch.bool)
    mask[:, :, :3] = True
    image[:, :, :, :3] = 2.0  # mark the masked columns in the image
    out = BatchAugment(hflip=1.0)({"image": image, "mask": mask, "name": ["a"] * 4})
    assert out["mask"][:, :, -3:].all() and not out["mask"][:, :, :-3].any()
    assert torch.equal(out["mask"], (out["image"] == 2.0).all(1))
    assert not BatchAugment().active
    jittered = BatchAugment(jitter=1.0)({"image": torch.rand(2, 3, 8, 8), "mask": mask[:2]})["image"]
    assert jittered.min() >= 0 and jittered.max() <= 1
    with pytest.raises(ConfigError):
        BatchAugment(hflip=2.0)
