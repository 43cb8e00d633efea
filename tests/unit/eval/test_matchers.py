"""``matcher=mnn | lightglue``: one matcher interface for the matching benchmarks, LightGlue on random weights saved in
the official key layout (no download), and a student that kept its descriptors matched with its base's weights."""

from __future__ import annotations

import copy
import json

import kornia.core.download
import kornia.feature as KF
import numpy as np
import pytest
import torch
from kornia.feature import LightGlue
from omegaconf import OmegaConf
from skimage import data as skdata

from semavoid.detectors import ALIKEDDetector, DISKDetector, XFeatDetector, build_detector, train_detection_only
from semavoid.errors import ConfigError, DataError, MissingResourceError
from semavoid.eval.hpatches.synthetic import write_homography_sequences
from semavoid.eval.matching.lightglue import LightGlueMatcher, lightglue_features_of, official_state
from semavoid.eval.matching.matchers import MutualNNMatcher, build_matcher
from semavoid.eval.matching.mnn import mutual_nn_match
from semavoid.features import Features, build_features
from semavoid.features.dense import DetectorFeatures
from semavoid.features.descriptors import DeDoDeDescriptor
from semavoid.io.weights import hub_cache_dir
from semavoid.losses import masked_distillation_kl
from semavoid.pipelines.evaluate import evaluate
from tests.conftest import compose_eval

USABLE = "aliked, dedodeb, dedodeg, disk, raco-aliked, superpoint, xfeat"
DISK_URL = "https://github.com/cvg/LightGlue/releases/download/v0.1_arxiv/disk_lightglue.pth"


def _random_lightglue(features: str = "disk", seed: int = 0) -> LightGlue:
    torch.manual_seed(seed)
    return LightGlue(None, **{k: v for k, v in LightGlue.features[features].items() if k != "weights"})


@pytest.fixture(scope="module")
def disk_lg(tmp_path_factory):
    """Random LightGlue ``disk`` weights in the official key layout (cvg/LightGlue's ``self_attn.<i>``...)."""
    path = tmp_path_factory.mktemp("lightglue") / "disk_lightglue.pth"
    torch.save(official_state(_random_lightglue()), path)
    return path


@pytest.fixture()
def hub(tmp_path, monkeypatch):
    """An empty torch hub cache of the test's own."""
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch_home"))
    hub_cache_dir().mkdir(parents=True)


@pytest.fixture()
def offline(hub, monkeypatch):
    """Any download fails, as it does offline (kornia reads cached files through this function too)."""

    def no_network(url, *args, **kwargs):
        raise OSError(f"no network for {getattr(url, 'full_url', url)}")

    monkeypatch.setattr(torch.hub, "load_state_dict_from_url", no_network)
    monkeypatch.setattr(kornia.core.download, "urlopen", no_network)  # kornia's own fetch, before torch's


def _features(n: int, seed: int, dim: int = 128, size: int = 64) -> Features:
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(dim, n)).astype(np.float32)
    kp = rng.uniform(0, size - 1, (n, 2)).astype(np.float32)
    return Features(kp, np.linspace(1, 0, n, dtype=np.float32), d / np.linalg.norm(d, axis=0))


def test_official_layout_loads_strictly_and_a_wrong_file_is_refused(disk_lg, tmp_path):
    state = torch.load(disk_lg, weights_only=True)
    assert any(k.startswith("self_attn.0.") for k in state) and not any(k.startswith("transformers.") for k in state)
    m = LightGlueMatcher("disk", weights=str(disk_lg))
    loaded = official_state(m.net)
    assert loaded.keys() == state.keys() and all(torch.equal(loaded[k], v) for k, v in state.items())
    assert not m.net.training
    partial = {k: v for k, v in state.items() if not k.startswith("log_assignment.8.")}
    torch.save(partial | {"extra.weight": torch.zeros(1)}, tmp_path / "bad.pth")
    with pytest.raises(DataError, match=r"missing \['log_assignment\.8\..*unexpected \['extra\.weight'\]") as e:
        LightGlueMatcher("disk", weights=str(tmp_path / "bad.pth"))
    assert "\n" not in str(e.value)
    torch.save(official_state(_random_lightglue("aliked", seed=1)), tmp_path / "aliked.pth")
    assert LightGlueMatcher("aliked", weights=str(tmp_path / "aliked.pth")).label == "lightglue:aliked"
    torch.save(official_state(_random_lightglue("xfeat")), tmp_path / "xfeat.pth")  # 64-D, 6 layers: not DISK's
    with pytest.raises(DataError, match=r"does not hold LightGlue 'disk' weights.*wrong shape .*'input_proj"):
        LightGlueMatcher("disk", weights=str(tmp_path / "xfeat.pth"))


def test_matches_are_kornias_lightgluematcher_on_the_same_weights(disk_lg, hub):
    # kornia's own LightGlueMatcher reads the same file from its cache name; semavoid's weights=null finds it there
    torch.save(torch.load(disk_lg, weights_only=True), hub_cache_dir() / "disk_lightglue_v0-1_arxiv-pth")
    params = {"filter_threshold": 0.0, "depth_confidence": -1, "width_confidence": -1}
    ours = LightGlueMatcher("disk", **params)
    theirs = KF.LightGlueMatcher("disk", params).eval()
    f0, f1 = _features(40, 0), _features(50, 1)
    m = ours.match(f0, f1, (64, 64), (64, 64))
    assert m.dtype == np.int64 and m.ndim == 2 and m.shape[1] == 2 and len(m) > 0
    assert (m[:, 0] < 40).all() and (m[:, 1] < 50).all()
    lafs = [KF.laf_from_center_scale_ori(torch.from_numpy(f.keypoints)[None]) for f in (f0, f1)]
    with torch.inference_mode():
        _, idx = theirs(
            torch.from_numpy(f0.descriptors.T), torch.from_numpy(f1.descriptors.T), *lafs, (64, 64), (64, 64)
        )
    np.testing.assert_array_equal(m, idx.numpy())
    assert ours.identity()["weights"] == "kornia:disk" and ours.label == "lightglue:disk"
    assert ours.identity()["weights_sha1"] == LightGlueMatcher("disk", weights=str(disk_lg)).identity()["weights_sha1"]
    assert ours.match(_features(1, 2), f1, (64, 64), (64, 64)).shape == (0, 2)
    with pytest.raises(ConfigError, match="take 128-D descriptors, the features have 64-D"):
        ours.match(_features(5, 3, dim=64), f1, (64, 64), (64, 64))
    partial = torch.load(disk_lg, weights_only=True)  # a file lacking learned weights where kornia looks
    partial = {k: v for k, v in partial.items() if not k.startswith("log_assignment.8.")}
    torch.save(partial, hub_cache_dir() / "disk_lightglue_v0-1_arxiv-pth")  # kornia remaps the official keys itself
    with pytest.raises(DataError, match="kornia's cached LightGlue 'disk' file lacks learned weights; delete it"):
        LightGlueMatcher("disk")


def test_mnn_is_unchanged_and_the_default(disk_lg):
    f0, f1 = _features(30, 0), _features(35, 1)
    sift = build_features({"name": "sift", "max_keypoints": 10})
    mnn = build_matcher(None, sift)
    assert isinstance(mnn, MutualNNMatcher) and mnn.identity() == {
        "class": "MutualNNMatcher",
        "name": "mnn",
        "metric": "l2",
        "ratio": None,
    }
    np.testing.assert_array_equal(
        mnn.match(f0, f1, (64, 64), (64, 64)), mutual_nn_match(f0.descriptors, f1.descriptors)
    )
    orb = build_features({"name": "orb", "max_keypoints": 10})
    assert build_matcher({"name": "mnn"}, orb).metric == "hamming"
    ratio = build_matcher({"name": "mnn", "ratio": 0.9}, sift)
    assert ratio.identity()["ratio"] == 0.9 and ratio.label == "mnn(ratio 0.9)"
    np.testing.assert_array_equal(
        ratio.match(f0, f1, (64, 64), (64, 64)), mutual_nn_match(f0.descriptors, f1.descriptors, ratio=0.9)
    )
    with pytest.raises(ConfigError, match="matcher.ratio"):
        build_matcher({"name": "mnn", "ratio": 0}, sift)


def test_weight_names_come_from_the_feature_method_or_the_configs(disk_lg):
    assert lightglue_features_of(DetectorFeatures(DISKDetector(), {"name": "own"}, max_keypoints=5)) == "disk"
    assert lightglue_features_of(DetectorFeatures(XFeatDetector(), {"name": "own"}, max_keypoints=5)) == "xfeat"
    aliked = DetectorFeatures(ALIKEDDetector("aliked-n16"), {"name": "own"}, max_keypoints=5)
    assert lightglue_features_of(aliked) == "aliked"
    tiny = DetectorFeatures(ALIKEDDetector("aliked-t16"), {"name": "own"}, max_keypoints=5)
    assert lightglue_features_of(tiny) is None  # 64-D descriptors: no LightGlue weights fit them
    demo = DetectorFeatures({"name": "tiny_cnn", "width": 4}, {"name": "sift"}, max_keypoints=5)
    assert lightglue_features_of(demo) is None
    dedode = DeDoDeDescriptor.__new__(DeDoDeDescriptor)  # a Misanthrope student's DeDoDe-B descriptor, unloaded
    dedode.kind, demo.descriptor = "B", dedode
    assert lightglue_features_of(demo) == "dedodeb"
    sift = build_features({"name": "sift", "max_keypoints": 10})
    assert lightglue_features_of(sift) == "sift"
    conf = {"name": "lightglue", "weights": str(disk_lg)}
    spec = {"name": "sift", "max_keypoints": 10, "lightglue": "disk"}  # a features config naming its weights
    assert build_matcher(conf, build_features(spec), spec).label == "lightglue:disk"
    assert build_matcher(conf | {"features": "disk"}, aliked).label == "lightglue:disk"  # matcher.features wins


def test_unusable_or_unknown_weights_and_options_fail_in_one_line(disk_lg):
    with pytest.raises(ConfigError, match=f"unknown LightGlue weights 'dsik'; valid: {USABLE}$"):
        LightGlueMatcher("dsik")
    orb = build_features({"name": "orb", "max_keypoints": 10})
    with pytest.raises(ConfigError, match=f"no LightGlue weights are trained for the features ORB.*{USABLE}"):
        build_matcher({"name": "lightglue"}, orb, {"name": "orb", "label": "ORB"})
    sift = build_features({"name": "sift", "max_keypoints": 10})
    with pytest.raises(ConfigError, match="'sift' weights read each keypoint's scale and orientation"):
        build_matcher({"name": "lightglue"}, sift)
    for bad, match in [({"name": "lightglue", "filter_treshold": 0.2}, "filter_treshold"), ({"name": "knn"}, "mnn")]:
        with pytest.raises(ConfigError, match=match) as e:
            build_matcher(bad, sift)
        assert "\n" not in str(e.value)


def test_missing_weight_files_name_the_url(offline, tmp_path):
    with pytest.raises(MissingResourceError, match="not found: matcher.weights=.*nope.pth.*official key layout") as e:
        LightGlueMatcher("disk", weights=str(tmp_path / "nope.pth"))
    assert "\n" not in str(e.value) and "matcher.weights=null" in str(e.value)
    with pytest.raises(MissingResourceError, match=f"are not cached and could not be downloaded.*'{DISK_URL}'") as e:
        LightGlueMatcher("disk")  # weights=null, nothing cached, offline: kornia's URL and cache path
    assert "\n" not in str(e.value) and str(hub_cache_dir() / "disk_lightglue_v0-1_arxiv-pth") in str(e.value)


@pytest.fixture()
def disk_hub(offline):
    """Random DISK weights as kornia's ``depth`` file in the torch hub cache (features=disk loads them offline)."""
    torch.manual_seed(0)
    torch.save({"extractor": KF.DISK().state_dict()}, hub_cache_dir() / "depth-save.pth")


def test_hpatches_with_lightglue_records_the_matcher(disk_lg, disk_hub, tmp_path, capsys):
    write_homography_sequences(tmp_path / "hp", {"v_astronaut": skdata.astronaut()}, size=(64, 48))
    base = ["+benchmark=hpatches", f"benchmark.root={tmp_path / 'hp'}", "benchmark.max_keypoints=32", "features=disk"]
    over = [*base, "matcher=lightglue", f"matcher.weights={disk_lg}", "matcher.filter_threshold=0"]
    res = evaluate(compose_eval(over, str(tmp_path)))["DISK"]
    assert res["pairs"] == 5 and res["matches_mean"] > 0 and res["matcher"] == "lightglue:disk"
    assert json.loads((tmp_path / "results.json").read_text()) == res
    info = json.loads((tmp_path / "info.json").read_text())
    assert info["matcher_settings"]["features"] == "disk" and info["matcher_settings"]["filter_threshold"] == 0
    assert "matcher: lightglue:disk" in capsys.readouterr().out
    mnn = evaluate(compose_eval(base, str(tmp_path)))["DISK"]  # the same cached features, matched by MNN
    assert mnn["matcher"] == "mnn" and mnn["matches_mean"] != res["matches_mean"]
    assert "matcher: mnn" in capsys.readouterr().out
    with pytest.raises(ConfigError, match="benchmark avoidance matches no features: matcher=lightglue"):
        evaluate(compose_eval(["+benchmark=avoidance", "matcher=lightglue"], str(tmp_path / "av")))
    with pytest.raises(ConfigError, match=r"unknown top-level key"):
        evaluate(compose_eval([*base, "+matchr=mnn"], str(tmp_path / "typo")))
    cfg = compose_eval([*base, "matcher=lightglue", "+matcher.treshold=1"], str(tmp_path / "typo2"))
    with pytest.raises(ConfigError, match=r"matcher lightglue got unknown option\(s\) \['treshold'\]; valid keys: \["):
        evaluate(cfg)
    assert OmegaConf.to_container(compose_eval([], str(tmp_path)).matcher) == {"name": "mnn", "ratio": None}


S = 32  # side of the student test's images


def _image(seed: int, shift: int = 0) -> np.ndarray:
    g = torch.Generator().manual_seed(seed)
    x = torch.nn.functional.avg_pool2d(torch.rand(1, 3, S + 2, S + 2, generator=g), 3, 1)[0]
    return (torch.roll(x, shift, dims=2).permute(1, 2, 0).numpy() * 255).astype(np.uint8)


def _at(det: DISKDetector, images: list[np.ndarray], keypoints: list[np.ndarray]) -> list[Features]:
    """``det``'s own descriptors at given keypoints (the same keypoints for every network compared), one pass."""
    x = torch.from_numpy(np.stack(images)).permute(0, 3, 1, 2).float() / 255
    with torch.no_grad():
        _, dense = det.eval().dense(x)
        descs = [
            det.describe(dense[i : i + 1], torch.from_numpy(kp)[None])[0].T.numpy() for i, kp in enumerate(keypoints)
        ]
    return [
        Features(kp, np.linspace(1, 0, len(kp), dtype=np.float32), np.ascontiguousarray(d))
        for kp, d in zip(keypoints, descs)
    ]


def _one_step(det: DISKDetector, params: list, base: DISKDetector, x: torch.Tensor) -> None:
    mask = torch.zeros(1, S, S, dtype=torch.bool)
    mask[:, :, : S // 2] = True  # the avoided class: the left half
    with torch.no_grad():
        target = base(x)
    det.train()
    masked_distillation_kl(target, det(x), mask).backward()
    torch.optim.Adam(params, lr=1e-2).step()
    det.eval()


def test_a_student_that_kept_its_descriptors_keeps_its_base_detectors_lightglue_weights(disk_lg):
    torch.manual_seed(0)
    base = DISKDetector().eval()
    student = build_detector({"name": "disk"}, load_weights=False)
    params = train_detection_only(student)
    student.load_state_dict(base.state_dict())
    moved = copy.deepcopy(base)  # student.trainable=all: the shared U-Net moves too
    images = [_image(0), _image(0, shift=3)]
    x = torch.from_numpy(images[0]).permute(2, 0, 1)[None].float() / 255
    _one_step(student, params, base, x)
    _one_step(moved, list(moved.parameters()), base, x)
    with torch.no_grad():
        assert (student(x) - base(x)).abs().max() > 1e-3  # the student's keypoint map changed
    kps = [f.keypoints for f in DetectorFeatures(base, {"name": "own"}, max_keypoints=16).extract_batch(images)]
    lg = build_matcher({"name": "lightglue", "weights": str(disk_lg), "filter_threshold": 0.0},
                       DetectorFeatures(student, {"name": "own"}, max_keypoints=16))  # fmt: skip
    assert lg.label == "lightglue:disk"  # inferred from the student's own (DISK) descriptors
    feats = {"base": _at(base, images, kps), "student": _at(student, images, kps), "moved": _at(moved, images, kps)}
    for a, b in zip(feats["base"], feats["student"]):
        assert np.array_equal(a.descriptors, b.descriptors)  # bit for bit
    matches = {name: lg.match(*f, (S, S), (S, S)) for name, f in feats.items()}
    assert len(matches["base"]) > 0 and np.array_equal(matches["student"], matches["base"])
    assert not np.array_equal(feats["moved"][0].descriptors, feats["base"][0].descriptors)
    assert not np.array_equal(matches["moved"], matches["base"])
