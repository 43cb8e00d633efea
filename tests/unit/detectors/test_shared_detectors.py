"""DISK, ALIKED, XFeat and Key.Net through kornia: teachers, students and baselines, on random weights saved in
kornia's own layouts (in a private torch hub cache, so the named weights load offline)."""

from __future__ import annotations

import kornia.feature as KF
import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from semavoid.cli.detect import _descriptor
from semavoid.detectors import build_detector, load_detector, response_to_logits, train_detection_only
from semavoid.detectors.export import export_state_dict
from semavoid.errors import ConfigError, DataError, MissingResourceError
from semavoid.features import build_features
from semavoid.features.dense import DetectorFeatures
from semavoid.io.weights import hub_cache_dir
from semavoid.losses import masked_distillation_kl
from tests.fixtures.hub import offline_hub
from tests.fixtures.hub import structured_image as _image

# name -> (kornia module with the official layout, how the release file wraps its state dict, weight name, cache file)
KORNIA = {
    "disk": (KF.DISK, lambda sd: {"extractor": sd}, "depth", "depth-save.pth"),
    "aliked": (lambda: KF.ALIKED("aliked-t16"), lambda sd: sd, "aliked-t16", "aliked-t16.pth"),
    "xfeat": (KF.XFeatModel, lambda sd: sd, "xfeat", "xfeat.pt"),
    "keynet": (lambda: KF.KeyNet(pretrained=False), lambda sd: {"state_dict": sd}, "keynet", "keynet_pytorch.pth"),
}
DESCRIBED = ["disk", "aliked", "xfeat"]
_TORCH_HUB_LOAD = torch.hub.load_state_dict_from_url  # kornia reads its cached files through it


@pytest.fixture(scope="module")
def hub(tmp_path_factory):
    """A torch hub cache holding random weights for every model, in kornia's layout; downloads fail."""
    with offline_hub(tmp_path_factory) as cache:
        torch.manual_seed(0)
        states = {}
        for name, (make, wrap, _, filename) in KORNIA.items():
            states[name] = make().state_dict()
            torch.save(wrap(states[name]), cache / filename)
        yield states


@pytest.fixture(scope="module")
def teachers(hub):
    return {name: build_detector({"name": name, "weights": KORNIA[name][2]}).eval() for name in KORNIA}


@pytest.mark.parametrize("name", list(KORNIA))
def test_named_weights_load_from_the_hub_cache_in_kornias_layout(name, hub, teachers):
    det = teachers[name]
    assert all(torch.equal(v, det.net.state_dict()[k]) for k, v in hub[name].items())
    if name == "aliked":  # the weight name chose the architecture, also for load_detector(<name>)
        assert det.model_name == "aliked-t16" and det.descriptor_dim == 64
        assert load_detector("aliked-t16").model_name == "aliked-t16"


@pytest.mark.parametrize("name", list(KORNIA))
def test_maps_at_input_resolution_padded_and_cropped(name, teachers):
    det = teachers[name]
    x = torch.cat([_image(40, 56), _image(40, 56, 1)])
    with torch.no_grad():
        logits = det(x)
        assert logits.shape == (2, 1, 40, 56) and logits.dtype == torch.float32 and torch.isfinite(logits).all()
        if name not in DESCRIBED:
            assert det.descriptor_dim == 0
            with pytest.raises(NotImplementedError, match="no descriptors"):
                det.dense(x)
            return
        logits2, dense = det.dense(x)
        kp, _ = det.detect(x, 7)
        desc = det.describe(dense, kp)
    assert torch.equal(logits, logits2)  # one pass gives both, and the same map as forward
    grid = {"disk": (48, 64), "aliked": (40, 56), "xfeat": (8, 8)}[name]  # padded to 16 / kornia's own / 1/8 of 64
    assert dense.shape == (2, det.descriptor_dim, *grid)
    assert desc.shape == (2, 7, det.descriptor_dim) and torch.allclose(desc.norm(dim=-1), torch.ones(2, 7))


def test_disk_logits_and_descriptors_are_kornias(teachers):
    det, x = teachers["disk"], _image()
    with torch.no_grad():
        f = det.net(x, n=20)[0]
        logits, dense = det.dense(x)
        desc = det.describe(dense, f.keypoints[None])[0]
    heat, _ = det.net.heatmap_and_dense_descriptors(x)
    assert torch.equal(logits, heat) and torch.equal(desc, f.descriptors)


def test_aliked_logits_and_sddh_descriptors_are_kornias(teachers):
    det, x = teachers["aliked"], _image()
    with torch.no_grad():
        f = det.net(x)[0]
        _, score = det.net.extract_dense_map(x)
        logits, dense = det.dense(x)
        desc = det.describe(dense, f.keypoints[None])[0]
    assert len(f.keypoints) > 5 and torch.allclose(logits, response_to_logits(score))
    assert torch.allclose(desc, f.descriptors, atol=1e-5)  # kornia's sub-pixel keypoints, kornia's SDDH


def test_xfeat_logits_are_log_heatmap_times_reliability_and_descriptors_kornias(teachers):
    det, x = teachers["xfeat"], _image()
    kornia_xfeat = KF.XFeat()
    kornia_xfeat.net = det.net
    kornia_xfeat.eval()
    with torch.no_grad():
        f = kornia_xfeat.detectAndCompute(x, top_k=30, detection_threshold=0.0)[0]
        logits, dense = det.dense(x)
        desc = det.describe(dense, f["keypoints"][None])[0]
        _, cells, rel = det.net(x)
    # the 64 cell channels laid out as kornia lays them out, the dustbin's share dropped, reliability bilinear
    heat = KF.XFeat._get_kpts_heatmap(cells)
    xy = KF.XFeat._create_xy(64, 64, x.device)[None].float()
    score = heat * kornia_xfeat._bilinear(rel, xy, 64, 64).view(1, 1, 64, 64)
    assert torch.allclose(logits.exp(), score, rtol=1e-4, atol=0)
    kx, ky = f["keypoints"].round().long().T
    assert torch.allclose(logits[0, 0, ky, kx].exp(), f["scores"], rtol=1e-4)
    assert len(desc) == 30 and torch.allclose(desc, f["descriptors"], atol=1e-6)


def test_wrong_layout_and_unknown_names_say_what_is_valid(tmp_path, hub):
    torch.save(KF.ALIKED("aliked-n16").state_dict(), tmp_path / "n16.pth")
    with pytest.raises(DataError) as err:
        build_detector({"name": "aliked", "model_name": "aliked-t16", "weights": str(tmp_path / "n16.pth")})
    assert "\n" not in str(err.value) and "size mismatch for block1.conv1.weight" in str(err.value)
    torch.save({"extractor": hub["disk"]}, tmp_path / "disk.pth")
    with pytest.raises(DataError, match=r"missing key\(s\) \(e\.g\. \['norm|skip1.*unexpected \(e\.g\. \['unet\."):
        build_detector({"name": "xfeat", "weights": str(tmp_path / "disk.pth")})
    with pytest.raises(ConfigError, match=r"registered detectors: aliked, classical, .*dedode_l, disk, keynet"):
        build_detector({"name": "alikd"})
    with pytest.raises(MissingResourceError, match="known: aliked-n16, aliked-n16rot, aliked-n32, aliked-t16"):
        build_detector({"name": "aliked", "weights": "aliked-n64"})
    with pytest.raises(ConfigError, match="kornia has aliked-t16, aliked-n16, aliked-n16rot, aliked-n32"):
        build_detector({"name": "aliked", "model_name": "aliked-x"})


@pytest.mark.parametrize("name", DESCRIBED)
def test_student_copy_trains_its_head_in_one_step_and_keeps_the_descriptors(name, teachers):
    teacher = teachers[name]
    student = build_detector({"name": name, "weights": KORNIA[name][2]}, load_weights=False)
    params = train_detection_only(student)  # before the copy: what load_state_dict brings is what is kept
    student.load_state_dict(teacher.state_dict())
    x = torch.cat([_image(), _image(seed=1)])
    mask = torch.zeros(2, 64, 64, dtype=torch.bool)
    mask[:, :, :32] = True
    with torch.no_grad():
        t_logits, t_dense = teacher.dense(x)
        assert torch.equal(student.eval()(x), t_logits)  # the student starts as a copy of the teacher
    student.train()
    assert 0 < sum(p.numel() for p in params) < sum(p.numel() for p in student.parameters())
    frozen_bn = [m for m in student.modules() if isinstance(m, torch.nn.BatchNorm2d) and not m.training]
    assert (len(frozen_bn) > 0) == (name != "disk")  # shared BatchNorms stay in eval mode under train()
    opt = torch.optim.AdamW(params, lr=1e-2, weight_decay=0.1)  # decoupled decay must not touch shared rows either
    masked_distillation_kl(t_logits, student(x), mask).backward()
    opt.step()
    student.eval()
    with torch.no_grad():
        s_logits, s_dense = student.dense(x)
    assert (s_logits - t_logits).abs().max() > 1e-3
    assert torch.equal(s_dense, t_dense)  # the descriptors are exactly the teacher's
    head = student.detection_parameters()
    for key, value in teacher.state_dict().items():
        new = student.state_dict()[key]
        if key not in head:
            assert torch.equal(new, value), key  # backbone, descriptor head, BatchNorm statistics
        elif head[key] is not None:  # DISK: only the heatmap row of the shared output convolution moved
            keep = torch.ones(len(value), dtype=torch.bool)
            keep[head[key]] = False
            assert torch.equal(new[keep], value[keep]) and not torch.equal(new[~keep], value[~keep]), key


def test_keynet_is_all_detection_and_trains(teachers):
    student = build_detector({"name": "keynet"}, load_weights=False)
    student.load_state_dict(teachers["keynet"].state_dict())
    params = train_detection_only(student)
    assert len(params) == len(list(student.parameters()))
    student.train()
    x = torch.cat([_image(32, 32), _image(32, 32, 1)])
    before = [p.detach().clone() for p in params]
    mask = torch.zeros(2, 32, 32, dtype=torch.bool)
    mask[:, :16] = True
    with torch.no_grad():
        target = teachers["keynet"](x)
    masked_distillation_kl(target, student(x), mask).backward()
    torch.optim.SGD(params, lr=0.1).step()
    assert any(not torch.equal(a, b) for a, b in zip(before, params))


@pytest.mark.parametrize("name", list(KORNIA))
def test_export_loads_strictly_into_kornias_class_and_back(name, teachers, tmp_path):
    det = teachers[name]
    spec = {"name": name} | ({"model_name": "aliked-t16"} if name == "aliked" else {})
    pth = export_state_dict(det, spec, tmp_path / "student")[0]
    kornia_module = KORNIA[name][0]()
    kornia_module.load_state_dict(torch.load(pth, weights_only=True), strict=True)
    x = _image(32, 32)
    with torch.no_grad():
        assert torch.equal(load_detector(pth)(x), det(x))
        assert torch.equal(load_detector(tmp_path / "student.safetensors")(x), det(x))


@pytest.mark.parametrize("name", DESCRIBED)
def test_descriptor_own_samples_the_detectors_descriptors_at_its_keypoints(name, teachers):
    det = teachers[name]
    image = (_image()[0].permute(1, 2, 0).numpy() * 255).astype(np.uint8)
    feats = DetectorFeatures(det, _descriptor("own"), max_keypoints=20).extract(image)
    x = torch.from_numpy(image).permute(2, 0, 1)[None].float() / 255
    with torch.no_grad():
        _, dense = det.dense(x)
        expected = det.describe(dense, torch.from_numpy(feats.keypoints)[None])[0].T.numpy()
    assert feats.descriptors.shape == (det.descriptor_dim, 20)
    np.testing.assert_allclose(feats.descriptors, expected, atol=1e-6)


def test_descriptor_own_needs_a_detector_with_descriptors():
    with pytest.raises(ConfigError, match=r"TinyCNN has no descriptors of its own.*aliked, .*disk, .*xfeat"):
        DetectorFeatures({"name": "tiny_cnn", "width": 4}, {"name": "own"}, max_keypoints=5)


def _uint8(x: torch.Tensor) -> np.ndarray:
    return (x[0].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)


def _kornia_reference(name, teachers, x, k):
    """The keypoints kornia's own call returns with budget ``k``."""
    net = teachers[name].net
    if name == "disk":
        return net(x, n=k)[0].keypoints
    if name == "aliked":
        ref = KF.ALIKED("aliked-t16", max_num_keypoints=k, detection_threshold=0.0).eval()
        ref.load_state_dict(net.state_dict())
        return ref(x)[0].keypoints
    ref = KF.XFeat()
    ref.net = net
    return ref.eval().detectAndCompute(x, top_k=k, detection_threshold=0.0)[0]["keypoints"]


@pytest.mark.parametrize("name", DESCRIBED)
def test_kornia_native_baselines_budget_order_exclusion(name, teachers):
    options = {"xfeat": {"detection_threshold": 0.0}}.get(name, {})
    method = build_features({"name": name, "weights": KORNIA[name][2], "max_keypoints": 25, **options})
    image = _uint8(_image())
    x = torch.from_numpy(image).permute(2, 0, 1)[None].float() / 255
    feats = method.extract(image)
    assert len(feats) == 25 and np.all(np.diff(feats.scores) <= 0)
    assert feats.descriptors.shape == (teachers[name].descriptor_dim, 25)
    np.testing.assert_allclose(np.linalg.norm(feats.descriptors, axis=0), 1, atol=1e-5)
    with torch.inference_mode():
        ref = _kornia_reference(name, teachers, x, 25).numpy()
    assert sorted(map(tuple, ref.round(3))) == sorted(map(tuple, feats.keypoints.round(3)))  # kornia's own call
    exclude = np.zeros(image.shape[:2], bool)
    exclude[:, :32] = True
    kept = method.extract(image, exclude)
    assert len(kept) and np.all(kept.keypoints[:, 0] >= 31.5)
    # the budget is filled from the allowed maxima, not just the allowed part of the unfiltered 25
    assert len(kept) > np.sum(feats.keypoints[:, 0] >= 31.5) and set(map(tuple, kept.keypoints[:5])) <= set(
        map(tuple, feats.keypoints)
    )
    assert method.identity()["weights"] == KORNIA[name][2] and len(method.identity()["weights_sha1"]) == 40


@pytest.mark.slow  # Key.Net on 6 pyramid levels, AffNet, OriNet and HardNet: about 6 s on a 2-core CPU
def test_keynet_affnet_hardnet_baseline_with_kornias_weights_from_the_cache(hub, monkeypatch):
    from kornia.feature.affine_shape import LAFAffNetShapeEstimator

    monkeypatch.setattr(torch.hub, "load_state_dict_from_url", _TORCH_HUB_LOAD)  # every file below is cached

    for make, filename in [
        (lambda: LAFAffNetShapeEstimator(False), "AffNet.pth"),
        (lambda: KF.OriNet(False), "OriNet.pth"),
        (lambda: KF.HardNet(False), "checkpoint_liberty_with_aug.pth"),
    ]:
        torch.save({"state_dict": make().state_dict()}, hub_cache_dir() / filename)
    keynet = {k: v.abs() if k.startswith("last_conv") else v for k, v in hub["keynet"].items()}  # a response > 0
    torch.save({"state_dict": keynet}, hub_cache_dir() / "keynet_pytorch.pth")
    method = build_features({"name": "keynet", "max_keypoints": 15})
    image = _uint8(_image(64, 64))
    feats = method.extract(image)
    assert 0 < len(feats) <= 15 and feats.descriptors.shape == (128, len(feats))
    exclude = np.zeros(image.shape[:2], bool)
    exclude[:32] = True
    assert np.all(method.extract(image, exclude).keypoints[:, 1] >= 30.5)  # kornia's mask, one level pixel of slack


def test_teacher_configs_compose_and_aliked_weights_follow_the_model(hub):
    with initialize_config_module("semavoid.conf", version_base="1.3"):
        for name in KORNIA:
            over = [f"teacher={name}"] + (["teacher.model_name=aliked-t16"] if name == "aliked" else [])
            spec = OmegaConf.to_container(compose("config", overrides=over).teacher, resolve=True)
            assert spec["name"] == name and spec["weights"] == KORNIA[name][2]
    assert build_detector(spec).net.state_dict().keys() == hub["keynet"].keys()
