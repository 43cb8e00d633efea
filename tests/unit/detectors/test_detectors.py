import pickle

import pytest
import torch

import semavoid
from semavoid.detectors import DETECTORS, Detector, build_detector, load_detector_weights, register_detector
from semavoid.errors import ConfigError, DataError, MissingResourceError
from semavoid.io.weights import hub_cache_dir, read_state_dict


@pytest.mark.parametrize(
    "spec",
    [{"name": "classical", "response": r} for r in ("hessian", "harris", "gftt", "dog")]
    + [{"name": "tiny_cnn", "width": 4}, {"_target_": "semavoid.detectors.TinyCNN", "width": 4}],
)
def test_logits_at_input_resolution_for_odd_sizes(spec):
    det = build_detector(spec)
    out = det(torch.rand(2, 3, 37, 29))
    assert out.shape == (2, 1, 37, 29) and out.dtype == torch.float32 and torch.isfinite(out).all()


def test_dedode_l_architecture_pads_and_crops():
    det = build_detector({"name": "dedode_l"})
    assert det(torch.rand(1, 3, 27, 21)).shape == (1, 1, 27, 21)


def test_classical_teacher_prefers_corners():
    img = torch.zeros(1, 3, 32, 32)
    img[..., 8:24, 8:24] = 1.0
    kp, _ = build_detector({"name": "classical", "response": "harris"}).detect(img, 4, nms=3)
    corners = {(8, 8), (23, 8), (8, 23), (23, 23)}
    assert all(min(abs(x - cx) + abs(y - cy) for cx, cy in corners) <= 3 for x, y in kp[0].tolist())


def test_registry_errors_list_valid_choices():
    with pytest.raises(ConfigError, match="registered detectors: .*tiny_cnn"):
        build_detector({"name": "nope"})
    with pytest.raises(ConfigError, match="unknown option.*widht.*valid options"):
        build_detector({"name": "tiny_cnn", "widht": 3})
    with pytest.raises(ConfigError, match="not a semavoid"):
        build_detector({"_target_": "torch.nn.Conv2d"})


def test_register_a_custom_detector():
    @register_detector("test_gradient_magnitude")
    class Grad(Detector):
        def logits(self, x):
            return x.mean(1, keepdim=True).diff(dim=-1, prepend=x[:, :1, :, :1]).abs()

    assert DETECTORS["test_gradient_magnitude"] is Grad
    assert build_detector({"name": "test_gradient_magnitude"})(torch.rand(1, 3, 8, 8)).shape == (1, 1, 8, 8)
    with pytest.raises(ValueError, match="already registered"):
        register_detector("test_gradient_magnitude")(semavoid.TinyCNN)


def test_weight_round_trip_from_state_dict_and_checkpoint(tmp_path):
    src = build_detector({"name": "tiny_cnn", "width": 4})
    torch.save(src.state_dict(), tmp_path / "w.pt")
    torch.save({"state_dict": {f"student.{k}": v for k, v in src.state_dict().items()}}, tmp_path / "c.ckpt")
    for f in ("w.pt", "c.ckpt"):
        dst = build_detector({"name": "tiny_cnn", "width": 4, "weights": str(tmp_path / f)})
        assert all(torch.equal(a, b) for a, b in zip(src.state_dict().values(), dst.state_dict().values()))


def test_dedode_official_layout_round_trip(tmp_path):
    src = build_detector({"name": "dedode_l"})
    # The official dedode_detector_L.pth is the bare kornia DeDoDeDetector state dict (encoder.*, decoder.*).
    torch.save(src.net.state_dict(), tmp_path / "dedode_detector_L.pth")
    dst = build_detector({"name": "dedode_l", "weights": str(tmp_path / "dedode_detector_L.pth")})
    key = "encoder.layers.0.weight"
    assert torch.equal(src.net.state_dict()[key], dst.net.state_dict()[key])


def test_wrong_architecture_weights_are_refused(tmp_path):
    torch.save(build_detector({"name": "tiny_cnn", "width": 4}).state_dict(), tmp_path / "w.pt")
    with pytest.raises(DataError, match="do not fit"):
        build_detector({"name": "tiny_cnn", "width": 8, "weights": str(tmp_path / "w.pt")})


def test_pickled_object_is_refused_without_running_code(tmp_path):
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    with open(tmp_path / "evil.pt", "wb") as f:
        pickle.dump({"state_dict": Evil()}, f)
    with pytest.raises(DataError, match="weights_only"):
        build_detector({"name": "tiny_cnn", "width": 4, "weights": str(tmp_path / "evil.pt")})
    assert not marker.exists()


class _Opaque:
    pass


def test_a_refused_pickle_is_one_line_naming_what_was_refused_without_torchs_advice(tmp_path):
    torch.save({"weight": torch.zeros(2), "extra": _Opaque()}, tmp_path / "obj.pt")
    with pytest.raises(DataError) as info:
        read_state_dict(tmp_path / "obj.pt")
    msg = str(info.value)
    assert "\n" not in msg and "_Opaque" in msg and "weights_only=True" in msg
    assert "weights_only=False" not in msg and "add_safe_globals" not in msg


def test_offline_named_weights_give_one_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path))

    def offline(*args, **kwargs):
        raise OSError("network unreachable")

    monkeypatch.setattr(torch.hub, "load_state_dict_from_url", offline)
    with pytest.raises(MissingResourceError) as err:
        build_detector({"name": "dedode_l", "weights": "L-upright"})
    msg = str(err.value)
    assert "dedode_detector_L.pth" in msg and "https://" in msg and str(hub_cache_dir()) in msg


def test_cached_named_weights_load_offline(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path))
    monkeypatch.setattr(torch.hub, "load_state_dict_from_url", lambda *a, **k: pytest.fail("no download expected"))
    src = build_detector({"name": "dedode_l"})
    hub_cache_dir().mkdir(parents=True)
    torch.save(src.net.state_dict(), hub_cache_dir() / "dedode_detector_L.pth")
    dst = build_detector({"name": "dedode_l"})
    load_detector_weights(dst, "L-upright")
    assert all(torch.equal(a, b) for a, b in zip(src.net.state_dict().values(), dst.net.state_dict().values()))


def test_unknown_weight_name_lists_known_names():
    with pytest.raises(MissingResourceError, match="known: demo-student, demo-teacher"):
        build_detector({"name": "tiny_cnn", "weights": "nope"})
