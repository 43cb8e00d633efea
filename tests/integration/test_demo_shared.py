"""The shared-backbone demo: the tiny_shared detector, its dense-SIFT teacher, the matching check, ablations and the
``demo_shared`` / ``fit_demo_shared_teacher`` recipes."""

from __future__ import annotations

import json

import kornia
import numpy as np
import pytest
import torch
import torch.nn.functional as F
from kornia.feature import DenseSIFTDescriptor
from omegaconf import OmegaConf

from semavoid.config import MatchingCheckConfig, parse_train_config
from semavoid.data import synthetic_datamodule
from semavoid.detectors import DenseSIFTDetector, build_detector
from semavoid.detectors.tiny_shared import sample_descriptor_grid
from semavoid.distill import DistillationModule
from semavoid.errors import ConfigError
from semavoid.eval.summary.matching_check import PHOTOS, matching_figures, skimage_photo, write_photo_sequences
from semavoid.pipelines.ablations import ablation_figures
from tests.conftest import REPO, TINY_TRAIN, compose_config, cpu_trainer

ASSET = REPO / "semavoid" / "assets" / "demo_shared_teacher.pt"
SMALL = {"name": "tiny_shared", "width": 4, "descriptor_dim": 8}
FAST = {"warmup_steps": 0, "lr": 1e-2}


def _images(b: int = 2, h: int = 40, w: int = 56) -> torch.Tensor:
    g = torch.Generator().manual_seed(0)
    return F.avg_pool2d(torch.rand(b, 3, h + 2, w + 2, generator=g), 3, 1)


@pytest.mark.parametrize("stride", [1, 2, 4])
def test_tiny_shared_maps_keypoints_and_descriptors(stride):
    det = build_detector({**SMALL, "descriptor_stride": stride}).eval()
    x = _images()
    with torch.no_grad():
        logits, dense = det.dense(x)
        assert logits.shape == (2, 1, 40, 56) and torch.equal(logits, det(x))  # forward = the dense pass's logits
        assert dense.shape == (2, 8, 40 // stride, 56 // stride)  # the padded batch (40 x 56) at 1/stride
        kp = torch.tensor([[[0.0, 0.0], [55.0, 39.0], [20.3, 11.7]]]).expand(2, -1, -1)
        d = det.describe(dense, kp)
    assert d.shape == (2, 3, 8) and torch.allclose(d.norm(dim=-1), torch.ones(2, 3))


def test_trunk_weights_start_the_keypoint_path_from_the_demo_tinycnn():
    shared = build_detector({"name": "tiny_shared", "trunk_weights": "demo-teacher"}).eval()
    tiny = build_detector({"name": "tiny_cnn", "weights": "demo-teacher"}).eval()
    x = _images()
    with torch.no_grad():
        assert torch.equal(shared(x), tiny(x))  # the same function: encoder and keypoint head are TinyCNN's layers
    with pytest.raises(ConfigError, match="unknown option|valid"):
        build_detector({"name": "tiny_shared", "trunk_weight": "demo-teacher"})


@pytest.mark.parametrize("stride", [1, 2, 4])
def test_descriptor_grid_reads_each_cell_at_its_block_centre(stride):
    dense = torch.randn(1, 5, 3, 4)
    i, j = torch.meshgrid(torch.arange(3), torch.arange(4), indexing="ij")
    centres = torch.stack([stride * j + (stride - 1) / 2, stride * i + (stride - 1) / 2], -1).reshape(1, -1, 2)
    got = sample_descriptor_grid(dense, centres.float(), stride)
    assert torch.allclose(got, F.normalize(dense.flatten(2).transpose(1, 2), dim=-1), atol=1e-6)


@pytest.mark.parametrize("stride", [2, 4])
def test_dense_sift_teacher_is_kornias_sift_at_the_student_grid(stride):
    teacher = build_detector({"name": "classical_sift", "descriptor_stride": stride})
    student = build_detector({**SMALL, "descriptor_dim": 128, "descriptor_stride": stride})
    x = _images(1, 64, 64)
    with torch.no_grad():
        t_logits, t_desc = teacher.dense(x)
        s_desc = student.dense(x)[1]
        reference = DenseSIFTDescriptor(padding=6)(kornia.color.rgb_to_grayscale(x))
    assert t_desc.shape == s_desc.shape and torch.equal(t_logits, build_detector({"name": "classical"})(x))
    # stride-1 row k is centred at pixel k - 1/2; cell i at stride*i + (stride-1)/2: row stride*i + stride/2
    c = stride // 2
    ref = reference[..., c::stride, c::stride][..., : t_desc.shape[-2], : t_desc.shape[-1]]
    inner = slice(16 // stride, -16 // stride)  # away from the zero padding of the bins
    assert torch.allclose(t_desc[..., inner, inner], ref[..., inner, inner], atol=1e-5)


@pytest.fixture
def data32():
    return synthetic_datamodule(avoid=["person"], size=32, num_train=8, num_val=2, num_test=2, batch_size=2)


def _dense_after_training(tmp_path, data, trainable: str, weight: float) -> tuple[dict, DistillationModule]:
    torch.manual_seed(0)
    m = DistillationModule(
        build_detector(SMALL), build_detector(SMALL), trainable=trainable, optim=FAST,
        loss={"descriptor_weight": weight},
    )  # fmt: skip
    before = {k: v.clone() for k, v in m.student.named_parameters()}
    cpu_trainer(tmp_path, max_steps=3, limit_val_batches=0).fit(m, datamodule=data)
    return before, m.eval()


def test_detection_head_keeps_the_encoder_and_descriptors_bit_identical(tmp_path, data32):
    before, m = _dense_after_training(tmp_path, data32, "detection_head", 0.0)
    head = set(m.student.detection_parameters())
    assert head and all(n.startswith(("keypoint_decoder.", "keypoint_out.")) for n in head)
    after = dict(m.student.named_parameters())
    assert all(torch.equal(before[n], after[n]) for n in before if n not in head)
    assert any(not torch.equal(before[n], after[n]) for n in head)
    x = _images(1, 32, 32)
    with torch.no_grad():
        assert torch.equal(m.student.dense(x)[1], m.teacher.dense(x)[1])
        assert not torch.equal(m.student(x), m.teacher(x))


def test_naive_training_moves_the_shared_encoder_and_so_the_descriptors(tmp_path, data32):
    before, m = _dense_after_training(tmp_path, data32, "all", 0.0)
    after = dict(m.student.named_parameters())
    assert not torch.equal(before["enc1.0.weight"], after["enc1.0.weight"])
    # the keypoint loss alone never reaches the descriptor head: it stays, but its input (the encoder) moved
    assert torch.equal(before["descriptor_out.1.weight"], after["descriptor_out.1.weight"])
    x = _images(1, 32, 32)
    with torch.no_grad():
        assert not torch.equal(m.student.dense(x)[1], m.teacher.dense(x)[1])


def test_fitting_from_dense_sift_without_class_masks_trains_the_descriptor_head(tmp_path):
    data = synthetic_datamodule(avoid=[], size=32, num_train=4, num_val=2, num_test=2, batch_size=2)
    torch.manual_seed(0)
    teacher = build_detector({"name": "classical_sift"})
    m = DistillationModule(
        teacher, build_detector({**SMALL, "descriptor_dim": 128}), student_init="scratch", optim=FAST,
        loss={"descriptor_weight": 1.0},
    )  # fmt: skip
    data.setup("fit")
    batch = next(iter(data.train_dataloader()))
    assert not batch["mask"].any()  # avoid=[]: the descriptor term covers every cell
    loss, out = m._loss(batch)
    assert torch.isfinite(loss) and loss.item() > out["kl"].item()  # 1 - cos of a random head is about 1
    loss.backward()
    assert m.student.descriptor_out[1].weight.grad.abs().sum() > 0


def test_skimage_photos_and_their_errors():
    camera = skimage_photo("camera")  # grey: repeated into RGB
    assert camera.shape == (512, 512, 3) and camera.dtype == np.uint8 and (camera[..., 0] == camera[..., 2]).all()
    assert skimage_photo("astronaut").shape == (512, 512, 3)
    with pytest.raises(ConfigError, match="not a photo of skimage.data"):
        skimage_photo("no_such_photo")
    with pytest.raises(ConfigError, match="not a photo"):
        skimage_photo("download_all")  # a function of skimage.data, never called
    for name in PHOTOS:  # all shipped in the wheel: nothing is downloaded
        assert skimage_photo(name).ndim == 3


class _NoiseDescriptors(DenseSIFTDetector):
    """The SIFT teacher's keypoints with descriptors of pure noise: what matching figures must tell apart."""

    def dense_maps(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logits, d = super().dense_maps(x)
        return logits, torch.randn(d.shape)  # new noise for every image


def test_matching_figures_separate_real_descriptors_from_noise(tmp_path):
    conf = MatchingCheckConfig(photos=["astronaut"], size=(160, 120), max_keypoints=256)
    seqs = write_photo_sequences(tmp_path, conf)
    assert seqs == ["v_astronaut"] and (tmp_path / "v_astronaut" / "H_1_6").is_file()
    sift = DenseSIFTDetector()
    detectors = {"sift": sift, "copy": sift, "noise": _NoiseDescriptors()}
    got = matching_figures(detectors, tmp_path, seqs, conf, reference="sift")
    assert set(got) == {
        f"{r}_{m}@3" for r in ("sift", "copy", "noise", "copy_cross", "noise_cross") for m in ("mma", "mha")
    }
    assert got["sift_mma@3"] > 0.8 and got["sift_mha@3"] == 1.0
    assert got["noise_mma@3"] < 0.2 and got["noise_mha@3"] == 0.0
    # against the reference's own features on image 1: the same detector scores as itself, noise as noise
    assert got["copy_cross_mma@3"] == got["copy_mma@3"] == got["sift_mma@3"]
    assert got["noise_cross_mma@3"] < 0.2 and got["noise_cross_mha@3"] == 0.0


def test_the_naive_ablation_is_a_config_group_choice_the_recipe_sweeps(tmp_path):
    main = compose_config(["+recipe=demo_shared"], str(tmp_path))
    naive = compose_config(["+recipe=demo_shared", "ablation=naive"], str(tmp_path))
    assert main.loss.descriptor_weight == 1.0 and naive.loss.descriptor_weight == 0.0  # λ of each
    assert naive.student.trainable == "all"
    parse_train_config(naive)
    recipe = OmegaConf.load(REPO / "semavoid" / "conf" / "recipe" / "demo_shared.yaml").hydra
    assert recipe.mode == "MULTIRUN" and recipe.sweeper.params.ablation == "none,naive"
    summary = {"teacher_on_mask": 0.3, "student_on_mask": 0.01, "kept_unmasked": 0.9, "reduction": 30.0,
               "teacher_mma@3": 0.8, "student_mma@3": 0.5, "student_cross_mha@3": 0.4, "k": 64}  # fmt: skip
    assert ablation_figures("naive", summary) == {
        "naive_on_mask": 0.01, "naive_mma@3": 0.5, "naive_cross_mha@3": 0.4, "naive_kept_unmasked": 0.9,
        "naive_reduction": 30.0,
    }  # fmt: skip


def test_fit_recipe_composes_with_the_sift_teacher_and_a_scratch_student(tmp_path):
    cfg = compose_config(["+recipe=fit_demo_shared_teacher"], str(tmp_path))
    parse_train_config(cfg)
    assert cfg.teacher.name == "classical_sift" and cfg.student.init == "scratch"
    assert cfg.data.avoid == [] and cfg.loss.descriptor_weight > 0
    assert cfg.teacher.descriptor_stride == cfg.student.detector.descriptor_stride


def test_shipped_teacher_loads_strictly_and_is_small():
    assert ASSET.is_file() and ASSET.stat().st_size < 1_000_000
    teacher = build_detector({"name": "tiny_shared", "weights": "demo-shared-teacher"})
    state = torch.load(ASSET, map_location="cpu", weights_only=True)
    assert set(state) == set(teacher.state_dict())
    assert all(torch.equal(v, teacher.state_dict()[k]) for k, v in state.items())


@pytest.mark.slow
def test_demo_shared_recipe_end_to_end_writes_the_matching_and_naive_figures(tmp_path):
    from tests.conftest import run_cli

    out = tmp_path / "run"
    small = [
        "summary.matching.photos=[astronaut]", "summary.matching.size=[96,64]", "summary.matching.max_keypoints=64",
    ]  # fmt: skip
    res = run_cli(["+recipe=demo_shared", *TINY_TRAIN, *small, f"hydra.sweep.dir={out}", "seed=3"], cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())  # the sweep's, written at its end
    for key in ("teacher_mma@3", "student_mma@3", "teacher_mha@3", "student_mha@3", "naive_mma@3", "naive_mha@3",
                "student_cross_mma@3", "student_cross_mha@3", "naive_cross_mma@3", "naive_cross_mha@3",
                "naive_on_mask", "naive_kept_unmasked", "student_on_mask", "kept_unmasked"):  # fmt: skip
        assert isinstance(summary[key], float), key
    assert summary["seed"] == 3 and summary["ablations"]["naive"] == [
        "loss.descriptor_weight=0.0",
        "student.trainable=all",
    ]
    naive = json.loads((out / "naive" / "summary.json").read_text())
    assert naive["student_mma@3"] == summary["naive_mma@3"] and naive["teacher_mma@3"] == summary["teacher_mma@3"]
    assert json.loads((out / "none" / "summary.json").read_text())["student_mma@3"] == summary["student_mma@3"]
    assert (out / "none" / "student.pt").is_file() and (out / "naive" / "student.pt").is_file()
    assert (out / "none" / "matching_photos" / "v_astronaut" / "6.ppm").is_file()
    assert "| naive |" in (out / "ablations.md").read_text()
    assert "naive" in res.stdout and "mma@3" in res.stdout
