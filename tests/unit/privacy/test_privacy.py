"""Privacy audit: the sparse feature image, budgets, masked metrics, the attack, and the benchmark end to end."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
import torch

from semavoid.cli.evaluate import evaluate
from semavoid.errors import ConfigError, MissingResourceError
from semavoid.features.descriptors import PatchDescriptor
from semavoid.privacy.inversion import InversionUNet
from semavoid.privacy.metrics import feature_leakage, masked_fidelity
from semavoid.privacy.probes import check_probes, mask_boxes
from semavoid.privacy.sparse import HKT, LKT, budget, sparse_feature_image
from tests.conftest import compose_eval, has_extra


def test_budgets_are_the_papers_fractions_of_the_pixels():
    assert budget(480, 640, LKT) == 829 and budget(480, 640, HKT) == 3287
    assert budget(4, 4, LKT) == 1  # never zero
    with pytest.raises(ConfigError):
        budget(10, 10, 0.0)


def test_sparse_feature_image_places_each_descriptor_at_its_pixel():
    kp = np.array([[1.2, 2.0], [0.6, 2.4], [3.0, 0.0]], np.float32)  # the first two round to pixel (x=1, y=2)
    desc = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], np.float32)
    img = sparse_feature_image(kp, desc, 4, 5, scores=np.array([9.0, 8.0, 7.0]))
    assert img.shape == (4, 4, 5)  # D=2 + occupancy + score rank
    assert img[:, 2, 1].tolist() == [1.0, 4.0, 1.0, 1.0]  # the better of the two keypoints wins the pixel
    assert img[:, 0, 3].tolist() == pytest.approx([3.0, 6.0, 1.0, 1 / 3])
    assert img[2].sum() == 2  # two occupied pixels, zeros elsewhere
    assert sparse_feature_image(np.zeros((0, 2)), np.zeros((8, 0)), 3, 3).abs().sum() == 0


def test_masked_fidelity_separates_the_class_from_the_rest():
    torch.manual_seed(0)
    target = torch.rand(3, 32, 32)
    mask = torch.zeros(32, 32, dtype=torch.bool)
    mask[:, :16] = True
    recon = target.clone()
    recon[:, :, :16] = 0.5  # the class is lost, the rest perfect... almost
    recon[:, :, 16:] += 0.01
    m = masked_fidelity(recon, target, mask)
    assert m["mae_out"] == pytest.approx(0.01, abs=1e-6) and m["psnr_out"] == pytest.approx(40.0, abs=0.01)
    assert m["mae_in"] == pytest.approx(float((target[:, :, :16] - 0.5).abs().mean()), rel=1e-5)
    assert m["error_ratio"] == pytest.approx(m["mae_in"] / 0.01, rel=1e-4) and m["ssim_in"] < m["ssim_out"]
    assert math.isnan(masked_fidelity(recon, target, torch.zeros(32, 32, dtype=torch.bool))["psnr_in"])


def test_feature_leakage_counts_keypoints_and_descriptor_ink():
    mask = np.zeros((10, 10), bool)
    mask[:, :5] = True
    kp = np.array([[1.0, 1.0], [7.0, 1.0], [2.0, 8.0], [9.0, 9.0]])
    desc = np.array([[3.0, 1.0, 1.0, 1.0]])  # ink 3 + 1 inside, of 6
    assert feature_leakage(kp, desc, mask) == {"keypoints_in_mask": 0.5, "ink_in_mask": pytest.approx(4 / 6)}


def test_patch_descriptor_and_unet_shapes():
    img = (np.arange(6 * 7 * 3) % 255).astype(np.uint8).reshape(6, 7, 3)
    d, kept = PatchDescriptor(3).describe(img, np.array([[0.0, 0.0], [3.0, 2.0]]))
    assert d.shape == (27, 2) and kept.all()
    assert np.allclose(d[:, 1].reshape(3, 3, 3)[1, 1], img[2, 3] / 255)  # the centre pixel is the keypoint's
    outs = InversionUNet(10, base=8, depth=2)(torch.rand(2, 10, 16, 24))
    assert [tuple(o.shape) for o in outs] == [(2, 3, 4, 6), (2, 3, 8, 12), (2, 3, 16, 24)]


def test_probes_say_what_is_missing(monkeypatch):
    with pytest.raises(ConfigError, match="source=prw"):
        check_probes(["reid"], "")
    with pytest.raises(ConfigError, match="unknown probe"):
        check_probes(["osnet"], "")
    monkeypatch.setitem(sys.modules, "ultralytics", None)  # not installed: `import ultralytics` raises ImportError
    with pytest.raises(MissingResourceError, match=r"semavoid\[seg\]"):
        check_probes(["yolo"], "yolov8x.pt")
    boxes = mask_boxes(np.pad(np.ones((5, 6), bool), 3))
    assert boxes.tolist() == [[3.0, 3.0, 9.0, 8.0]]


@pytest.mark.skipif(not has_extra("ultralytics"), reason="ultralytics not installed (tests/requirements-extras.txt)")
def test_the_yolo_probe_with_ultralytics_installed_needs_only_its_weights(extras):
    with pytest.raises(ConfigError, match="yolo_weights"):
        check_probes(["yolo"], "")
    check_probes(["yolo"], "yolov8x.pt")  # checked before any training: nothing else is missing


@pytest.mark.slow
def test_privacy_benchmark_runs_end_to_end(tmp_path):
    over = [
        "+benchmark=privacy", "benchmark.size=32", "benchmark.num_attack=16", "benchmark.num_audit=4",
        "benchmark.steps=5", "benchmark.base_channels=8", "benchmark.depth=2", "benchmark.budgets={hkt: 0.05}",
        "compare=[demo_teacher,demo_student]", "compare_overrides={descriptor: {name: patch, size: 3}}",
    ]  # fmt: skip
    res = evaluate(compose_eval(over, str(tmp_path)))
    for label in ("demo-teacher", "demo-student"):
        m = res[label]
        assert {"psnr_in@hkt", "psnr_out@hkt", "error_ratio@hkt", "ink_in_mask@hkt"} <= set(m)
        assert (tmp_path / label / "privacy_report.md").is_file()
        assert (tmp_path / label / "attack" / "hkt.ckpt").is_file()
    assert (tmp_path / "grid_inversion@hkt.png").is_file() and "error_ratio@hkt" in (
        tmp_path / "comparison.md"
    ).read_text()
    again = evaluate(compose_eval(over, str(tmp_path)))  # the attack checkpoint and the features are reused
    assert again["demo-teacher"]["psnr_in@hkt"] == pytest.approx(res["demo-teacher"]["psnr_in@hkt"])


def test_attack_and_audit_images_never_overlap_and_bad_settings_fail(tmp_path):
    import cv2
    from skimage import data as skdata

    from semavoid.errors import DataError
    from semavoid.privacy.data import check_disjoint, folder_split

    for d in ("attack", "audit", "masks"):
        (tmp_path / d).mkdir()
    cv2.imwrite(str(tmp_path / "attack" / "x.png"), skdata.camera()[:64, :64])
    cv2.imwrite(str(tmp_path / "audit" / "y.png"), skdata.camera()[:64, :64])  # the same picture, another name
    cv2.imwrite(str(tmp_path / "masks" / "y.png"), np.full((64, 64), 255, np.uint8))
    attack = folder_split(str(tmp_path / "attack"), 32)
    audit = folder_split(str(tmp_path / "audit"), 32, str(tmp_path / "masks"), {"person": 255}, ["person"])
    assert audit[0]["image"].shape == (32, 32, 3) and audit[0]["mask"].all()
    with pytest.raises(DataError, match="both in the attacker's training set and in the audited set"):
        check_disjoint(attack, audit)
    for bad in ("benchmark.num_attack=0", "benchmark.budgets.lkt=2.0", "benchmark.size=30"):
        with pytest.raises(ConfigError):
            evaluate(compose_eval(["+benchmark=privacy", "features=demo_teacher", bad], str(tmp_path / "o")))


@pytest.mark.slow
def test_the_attack_recovers_less_of_the_class_from_the_students_features(tmp_path):
    # A reduced CPU version of the README's demonstration (64x64, 96 attack images, 150 steps; about 90 s):
    # measured (seed 0) error ratio (MAE in the masks / outside): teacher 1.47, student 1.94; MAE outside 0.139 / 0.130.
    over = [
        "+benchmark=privacy", "benchmark.size=64", "benchmark.num_attack=96", "benchmark.num_audit=16",
        "benchmark.steps=150", "benchmark.base_channels=8", "benchmark.budgets={hkt: 0.02}",
        "compare=[demo_teacher,demo_student]", "compare_overrides={descriptor: {name: patch, size: 5}}",
    ]  # fmt: skip
    res = evaluate(compose_eval(over, str(tmp_path)))
    t, s = res["demo-teacher"], res["demo-student"]
    assert s["keypoints_in_mask@hkt"] < 0.02 < t["keypoints_in_mask@hkt"]
    assert s["error_ratio@hkt"] > 1.15 * t["error_ratio@hkt"]
    assert s["mae_in@hkt"] > t["mae_in@hkt"] and abs(s["mae_out@hkt"] - t["mae_out@hkt"]) < 0.03


def _vgg16_file(tmp_path):
    """A randomly initialised VGG16 in torchvision's key layout (the layout of vgg16-397923af.pth)."""
    from semavoid.privacy.perceptual import VGG16Features

    torch.manual_seed(0)
    net = VGG16Features(["relu5_3"])  # every conv layer
    state = {k: v for k, v in net.state_dict().items()} | {"classifier.0.weight": torch.zeros(2, 2)}
    torch.save(state, tmp_path / "vgg16.pth")
    return tmp_path / "vgg16.pth", net


@pytest.mark.skipif(not has_extra("torchvision"), reason="torchvision not installed (tests/requirements-extras.txt)")
def test_vgg16_layout_is_torchvisions(extras):
    import torchvision

    from semavoid.privacy.perceptual import VGG16Features

    tv = torchvision.models.vgg16(weights=None).features.state_dict()
    ours = VGG16Features(["relu5_3"]).state_dict()
    assert {f"features.{k}": v.shape for k, v in tv.items()} == {k: v.shape for k, v in ours.items()}


def test_the_perceptual_loss_loads_a_torchvision_vgg16_file(tmp_path):
    from semavoid.privacy.perceptual import PerceptualLoss

    path, full = _vgg16_file(tmp_path)
    loss = PerceptualLoss(str(path), ["relu1_2", "relu3_3"])
    x = torch.rand(2, 3, 32, 32)
    taps = loss.vgg(x)
    assert [t.shape[1] for t in taps] == [64, 256]
    # the same weights as the full network: relu3_3 is its layer 15
    assert torch.allclose(taps[1], full.features[:16]((x - full.mean) / full.std))
    assert loss(x, x).item() == 0.0 and loss(x, torch.rand_like(x)).item() > 0
    assert not any(p.requires_grad for p in loss.parameters())
    with pytest.raises(ConfigError, match="valid"):
        PerceptualLoss(str(path), ["relu9_9"])
    with pytest.raises(MissingResourceError, match="vgg16-missing.pth"):
        PerceptualLoss("http://127.0.0.1:9/vgg16-missing.pth")  # nothing listens there: the offline message


def test_attack_with_the_perceptual_term_trains_and_keeps_vgg_out_of_its_checkpoint(tmp_path):
    path, _ = _vgg16_file(tmp_path)
    over = [
        "+benchmark=privacy", "benchmark.size=32", "benchmark.num_attack=8", "benchmark.num_audit=2",
        "benchmark.steps=3", "benchmark.base_channels=8", "benchmark.depth=2", "benchmark.budgets={hkt: 0.05}",
        "features=demo_teacher", "features.descriptor={name: patch, size: 3}", "benchmark.perceptual_weight=0.1",
        f"benchmark.perceptual_weights={path}", "benchmark.perceptual_layers=[relu1_2,relu2_2]",
    ]  # fmt: skip
    res = evaluate(compose_eval(over, str(tmp_path / "out")))
    assert "psnr_in@hkt" in next(iter(res.values()))
    ckpt = next((tmp_path / "out").rglob("hkt.ckpt"))
    state = torch.load(ckpt, weights_only=True)["state_dict"]
    assert state and all(k.startswith("net.") for k in state)
    assert torch.load(ckpt, weights_only=True)["hyper_parameters"]["perceptual_weight"] == 0.1


def _counting(monkeypatch):
    """Count the attacks the benchmark trains (reuse from a checkpoint happens inside, so every call is counted)."""
    import semavoid.privacy.benchmark as benchmark
    from semavoid.privacy import fixed_attacker

    fixed_attacker.reset()
    calls = []
    real = benchmark.train_attack
    monkeypatch.setattr(benchmark, "train_attack", lambda *a: calls.append(a[2]) or real(*a))
    return calls


@pytest.mark.slow  # three tiny compare runs: about 25 s on 2 CPU cores
def test_fixed_attack_is_trained_once_and_applied_to_every_method(tmp_path, monkeypatch):
    import json

    over = [
        "+benchmark=privacy", "benchmark.size=32", "benchmark.num_attack=8", "benchmark.num_audit=2",
        "benchmark.steps=2", "benchmark.base_channels=8", "benchmark.depth=2", "benchmark.budgets={hkt: 0.05}",
        "compare=[demo_teacher,demo_student]", "compare_overrides={descriptor: {name: patch, size: 3}}",
        "benchmark.attacker_features=demo_teacher", "benchmark.attacker_overrides={descriptor: {name: patch, size: 3}}",
    ]  # fmt: skip
    calls = _counting(monkeypatch)
    res = evaluate(compose_eval([*over, "benchmark.attack=fixed"], str(tmp_path / "fixed")))
    # one attack per budget (the composed budgets are lkt and hkt), in the first method's folder only
    assert sorted(c.name for c in calls) == ["fixed-hkt.ckpt", "fixed-lkt.ckpt"]
    assert {c.parent.parent.name for c in calls} == {"demo-teacher"}
    for label in ("demo-teacher", "demo-student"):
        info = json.loads((tmp_path / "fixed" / label / "info.json").read_text())
        assert info["attack"] == "fixed" and info["attacker_features"] == "demo_teacher" and "psnr_in@hkt" in res[label]
    calls.clear()
    evaluate(compose_eval(over, str(tmp_path / "adaptive")))
    assert sorted(f"{c.parent.parent.name}/{c.name}" for c in calls) == [
        f"{m}/{b}.ckpt" for m in ("demo-student", "demo-teacher") for b in ("hkt", "lkt")
    ]
    assert json.loads((tmp_path / "adaptive" / "demo-student" / "info.json").read_text())["attack"] == "adaptive"
    sift = [*over[:-1], "benchmark.attacker_overrides=null", "benchmark.attack=fixed"]  # 128-dim SIFT vs 27-dim patches
    with pytest.raises(ConfigError, match="attack=fixed.*128-dim"):
        evaluate(compose_eval(sift, str(tmp_path / "bad")))
    with pytest.raises(ConfigError, match="attack must be one of"):
        evaluate(compose_eval([*over, "benchmark.attack=oracle"], str(tmp_path / "bad2")))


def test_the_refined_attacker_cascades_two_unets():
    from semavoid.privacy.inversion import InversionModule

    plain, refined = InversionModule(5, 8, 2), InversionModule(5, 8, 2, refine=True)
    x = torch.rand(1, 5, 16, 16)
    assert len(refined._outputs(x)) == 2 * len(plain._outputs(x)) == 6 and refined(x).shape == (1, 3, 16, 16)
    assert refined.refine_net.enc[0][0].in_channels == 5 + 3  # the features and the coarse reconstruction
