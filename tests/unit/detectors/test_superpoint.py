"""SuperPoint on random weights saved in the released layout (``superpoint_v1.pth``'s keys, in a private torch hub
cache, so the named weights load offline): strict loading, maps, the upstream's descriptor sampling, one
detection-head-only distillation step, export, the features config and LightGlue's SuperPoint weights."""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from kornia.feature import LightGlue
from omegaconf import OmegaConf

from semavoid.data import synthetic_datamodule
from semavoid.detectors import SuperPointDetector, build_detector, load_detector
from semavoid.detectors.export import export_onnx, export_state_dict
from semavoid.distill import DistillationModule
from semavoid.errors import DataError, MissingResourceError
from semavoid.eval.matching.lightglue import lightglue_features_of, official_state
from semavoid.eval.matching.matchers import build_matcher
from semavoid.features import build_features
from tests.conftest import compose_config, compose_eval, cpu_trainer
from tests.fixtures.hub import offline_hub
from tests.fixtures.hub import structured_image as _image

# the released file's keys: name -> (out channels, in channels, kernel)
LAYOUT = {
    "conv1a": (64, 1, 3), "conv1b": (64, 64, 3), "conv2a": (64, 64, 3), "conv2b": (64, 64, 3),
    "conv3a": (128, 64, 3), "conv3b": (128, 128, 3), "conv4a": (128, 128, 3), "conv4b": (128, 128, 3),
    "convPa": (256, 128, 3), "convPb": (65, 256, 1), "convDa": (256, 128, 3), "convDb": (256, 256, 1),
}  # fmt: skip
KEYS = [f"{m}.{p}" for m in LAYOUT for p in ("weight", "bias")]
KEPT = [k for k in KEYS if not k.startswith("convP")]  # the encoder and the descriptor head


def released_state(seed: int = 0) -> dict[str, torch.Tensor]:
    """Random weights under the released keys (He-scaled, so the ReLU features neither vanish nor explode)."""
    g = torch.Generator().manual_seed(seed)
    state = {}
    for name, (cout, cin, k) in LAYOUT.items():
        state[f"{name}.weight"] = torch.randn(cout, cin, k, k, generator=g) * math.sqrt(2 / (cin * k * k))
        state[f"{name}.bias"] = torch.randn(cout, generator=g) * 0.01
    return state


@pytest.fixture(scope="module")
def hub(tmp_path_factory):
    """A torch hub cache holding ``superpoint_v1.pth`` (legacy serialisation, as the 2018 file); downloads fail."""
    with offline_hub(tmp_path_factory) as cache:
        state = released_state()
        torch.save(state, cache / "superpoint_v1.pth", _use_new_zipfile_serialization=False)
        yield state


@pytest.fixture(scope="module")
def teacher(hub):
    return build_detector({"name": "superpoint", "weights": "superpoint"}).eval()


def test_released_layout_loads_strictly_and_a_wrong_or_missing_file_is_one_line(hub, teacher, tmp_path, monkeypatch):
    assert teacher.state_dict().keys() == hub.keys()
    assert all(torch.equal(v, teacher.state_dict()[k]) for k, v in hub.items())
    torch.save({**hub, "convDc.weight": torch.zeros(1)}, tmp_path / "extra.pth")
    with pytest.raises(DataError, match=r"1 unexpected \(e\.g\. \['convDc\.weight'\]\)"):
        build_detector({"name": "superpoint", "weights": str(tmp_path / "extra.pth")})
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "empty"))
    monkeypatch.setattr(torch.hub, "load_state_dict_from_url", lambda url, *a, **k: (_ for _ in ()).throw(OSError()))
    with pytest.raises(MissingResourceError) as err:
        build_detector({"name": "superpoint", "weights": "superpoint"})
    message = str(err.value)
    assert "\n" not in message and "superpoint_v1.pth" in message
    assert "https://github.com/magicleap/SuperPointPretrainedNetwork/raw/master/superpoint_v1.pth" in message


def test_maps_shapes_and_logits_are_the_log_of_superpoints_heatmap(teacher):
    x = torch.cat([_image(44, 52), _image(44, 52, 1)])
    with torch.no_grad():
        logits = teacher(x)
        logits2, dense = teacher.dense(x)
        kp, _ = teacher.detect(x, 7)
        desc = teacher.describe(dense, kp)
        # the upstream's heatmap: softmax over 65 channels, dustbin dropped, (h, w, 8, 8) cells laid out row-major
        grey = 0.299 * x[:, :1] + 0.587 * x[:, 1:2] + 0.114 * x[:, 2:]
        padded = F.pad(grey, (0, 4, 0, 4))  # 44x52 -> 48x56
        cells = teacher._keypoint_cells(teacher._encode(padded.expand(-1, 3, -1, -1)))
    assert logits.shape == (2, 1, 44, 52) and logits.dtype == torch.float32 and torch.isfinite(logits).all()
    assert torch.equal(logits, logits2) and dense.shape == (2, 256, 6, 7)
    assert desc.shape == (2, 7, 256) and torch.allclose(desc.norm(dim=-1), torch.ones(2, 7))
    b, _, h, w = cells.shape
    heat = cells.softmax(1)[:, :-1].permute(0, 2, 3, 1).reshape(b, h, w, 8, 8)
    heat = heat.permute(0, 1, 3, 2, 4).reshape(b, 1, h * 8, w * 8)[..., :44, :52]
    assert torch.allclose(logits.exp(), heat, rtol=1e-4, atol=1e-7)


def test_descriptors_are_sampled_as_the_upstream_samples_them(teacher):
    dense = torch.randn(1, 256, 8, 8)  # the 1/8 grid of a 64x64 image: cell u sits at x = 3.5 + 8.5 u
    unit = F.normalize(dense, dim=1)
    kp = torch.tensor([[[12.0, 12.0], [3.5, 20.5], [16.25, 3.5]]])
    got = teacher.describe(dense, kp)[0]
    assert torch.allclose(got[0], unit[0, :, 1, 1], atol=1e-6)
    assert torch.allclose(got[1], unit[0, :, 2, 0], atol=1e-6)
    assert torch.allclose(got[2], F.normalize(unit[0, :, 0, 1] + unit[0, :, 0, 2], dim=0), atol=1e-6)
    assert teacher.describe(dense, torch.zeros(1, 0, 2)).shape == (1, 0, 256)


def test_one_detection_head_step_keeps_encoder_and_descriptors(teacher, tmp_path):
    data = synthetic_datamodule(avoid=["person"], size=64, num_train=2, num_val=2, num_test=2, batch_size=2)
    student = build_detector({"name": "superpoint"})
    module = DistillationModule(teacher, student, trainable="detection_head", optim={"warmup_steps": 0, "lr": 1e-2})
    data.setup("fit")
    images = next(iter(data.val_dataloader()))["image"]
    with torch.no_grad():
        logits0, desc0 = student.dense(images)
    cpu_trainer(tmp_path, max_steps=1, limit_val_batches=0).fit(module, datamodule=data)
    student.eval()
    with torch.no_grad():
        logits1, desc1 = student.dense(images)
    assert torch.equal(desc0, desc1) and not torch.equal(logits0, logits1)
    state, before = student.state_dict(), teacher.state_dict()
    assert all(torch.equal(state[k], before[k]) for k in KEPT)
    assert not torch.equal(state["convPb.weight"], before["convPb.weight"])


def test_export_round_trip_in_the_released_layout(teacher, tmp_path):
    pth, st, sidecar = export_state_dict(teacher, {"name": "superpoint"}, tmp_path / "student")
    state = torch.load(pth, weights_only=True)
    assert list(state) == KEYS
    SuperPointDetector().load_state_dict(state, strict=True)
    x = _image(32, 40)
    with torch.no_grad():
        ref = teacher(x)
        assert torch.equal(load_detector(pth)(x), ref) and torch.equal(load_detector(st)(x), ref)
        sidecar.unlink()  # no sidecar: the architecture is inferred from the key layout
        assert torch.equal(load_detector(pth)(x), ref)
    if importlib.util.find_spec("onnxruntime"):
        assert export_onnx(teacher, tmp_path / "student", (32, 40))["max_abs_diff"] < 1e-4


def test_features_config_applies_the_upstream_extraction_and_lightglue_superpoint(teacher, tmp_path):
    cfg = compose_eval(["features=superpoint", "features.max_keypoints=40"], str(tmp_path))
    spec = OmegaConf.to_container(cfg.features, resolve=True)
    method = build_features(spec)
    image = (_image()[0].permute(1, 2, 0).numpy() * 255).astype(np.uint8)
    feats = method.extract(image)
    assert 0 < len(feats) <= 40 and feats.descriptors.shape == (256, len(feats))
    assert np.all(feats.scores > math.log(0.005)) and np.all(np.diff(feats.scores) <= 0)
    assert np.all((feats.keypoints >= 4) & (feats.keypoints < 60))
    assert method.identity()["nms"] == 9 and method.identity()["logit_threshold"] == pytest.approx(math.log(0.005))
    assert lightglue_features_of(method) == "superpoint"
    torch.manual_seed(0)
    lg = LightGlue(None, **{k: v for k, v in LightGlue.features["superpoint"].items() if k != "weights"})
    torch.save(official_state(lg), tmp_path / "superpoint_lightglue.pth")
    matcher = build_matcher({"name": "lightglue", "weights": str(tmp_path / "superpoint_lightglue.pth")}, method, spec)
    assert matcher.label == "lightglue:superpoint"
    matches = matcher.match(feats, feats, (64, 64), (64, 64))
    assert matches.ndim == 2 and matches.shape[1] == 2


def test_teacher_config_and_recipe_compose(hub, tmp_path):
    cfg = compose_config(["+recipe=misanthrope_superpoint"], str(tmp_path))
    assert OmegaConf.to_container(cfg.teacher) == {"name": "superpoint", "weights": "superpoint"}
    assert cfg.student.init == "teacher" and cfg.loss.descriptor_weight > 0 and cfg.data.size % 8 == 0
