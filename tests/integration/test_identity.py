"""Cache identities are derived from constructors: for every registered feature method, detector, mask source and
matcher, changing any constructor argument to another valid value changes the identity, and equal configs give
equal identities. Built on random weights saved in kornia's layouts in a private torch hub cache (no download)."""

from __future__ import annotations

import inspect
import os
import re
import shutil
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

import kornia.feature as KF
import numpy as np
import pytest
import torch
from kornia.feature import LightGlue

from semavoid.detectors import DETECTORS
from semavoid.eval.matching.lightglue import LightGlueMatcher, official_state
from semavoid.eval.matching.matchers import MATCHERS, MutualNNMatcher
from semavoid.features import FEATURE_METHODS, build_features
from semavoid.features.h5 import identity_json
from semavoid.features.kornia_native import _keynet_weights
from semavoid.identity import Identified
from semavoid.io.weights import hub_cache_dir
from semavoid.masks import LiteSegNet
from semavoid.masks.base import MASK_SOURCES
from tests.conftest import REPO
from tests.fixtures.coco import write_tiny_coco

LABELS = ("background", "person", "car")
TINY = {"name": "tiny_cnn", "width": 4}
FRAMES = np.random.default_rng(0).integers(0, 255, (3, 24, 24, 3), dtype=np.uint8)

# (kind:name, argument) -> other valid values to try, in order, when the type alone does not give one
ALTERNATIVES: dict[tuple[str, str], list[Any]] = {
    ("features:detector", "detector"): [{"name": "tiny_cnn", "width": 8}],
    ("features:detector", "descriptor"): [{"name": "sift"}],
    ("features:detector", "nms"): [5],
    ("features:detector", "selection"): ["dedode"],
    ("features:detector", "logit_threshold"): [-1.0],
    ("features:detector", "refine"): ["quadratic"],
    ("features:disk", "weights"): ["epipolar"],
    ("features:aliked", "weights"): ["aliked-t16"],
    ("features:xfeat", "weights"): ["<xfeat file>"],
    ("detector:aliked", "model_name"): ["aliked-t16"],
    ("detector:classical", "response"): ["harris"],
    ("detector:classical_sift", "response"): ["harris"],
    ("detector:dedode_l", "amp_dtype"): ["bfloat16"],
    ("detector:tiny_shared", "trunk_weights"): ["demo-teacher"],
    ("mask:synthetic", "avoid"): [["car"]],
    ("mask:folder", "root"): ["<folder b>"],
    ("mask:folder", "classes"): [{"person": 255}],
    ("mask:folder", "avoid"): [[]],
    ("mask:coco", "annotations"): ["<coco copy>"],
    ("mask:coco", "avoid"): [["car"]],
    ("mask:background", "frames"): [255 - FRAMES],
    ("mask:background", "avoid"): [["person"]],
    ("mask:background", "class_name"): ["moving"],
    ("mask:background", "method"): ["mog2"],
    ("mask:background", "threshold"): [10.0],
    ("mask:segnet", "avoid"): [["car"]],
    ("mask:segnet", "model"): ["<segnet module>"],
    ("mask:segnet", "labels"): [("background", "car", "person")],
    ("mask:segnet", "weights"): ["<segnet b>"],
    ("matcher:mnn", "metric"): ["hamming"],
    ("matcher:mnn", "ratio"): [0.9],
    ("matcher:lightglue", "weights"): ["<lightglue b>"],
    ("matcher:lightglue", "filter_threshold"): [0.2],
}
# arguments whose value, written out, normalises to what the default stood for: the identity must not change
SAME: dict[tuple[str, str], Any] = {
    ("features:detector", "nms"): 3,  # None: 3 with selection=nms
    ("features:aliked", "model_name"): "aliked-n16",  # None: the architecture of the weights
    ("features:disk", "weights"): "depth",
}
# arguments with no other value buildable here, and why
UNTESTED = {
    ("mask:segnet", "backend"): "the ultralytics back-end needs the seg extra and YOLO weights",
    ("mask:segnet", "confidence"): "read by the ultralytics back-end only",
    ("mask:segnet", "cpu_nms_fallback"): "read by the ultralytics back-end only",
    ("matcher:lightglue", "features"): "each LightGlue weight file is trained for one kind of features",
    ("features:aliked", "model_name"): "another architecture needs its own weights (covered by weights=)",
}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A torch hub cache with random weights of every kornia model named here, and the files the configs name."""
    root = tmp_path_factory.mktemp("identity")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("TORCH_HOME", str(root / "torch_home"))
        hub_cache_dir().mkdir(parents=True)
        torch.manual_seed(0)

        def cache(urls: list[str], state: dict) -> None:
            torch.save(state, hub_cache_dir() / os.path.basename(urlparse(urls[-1]).path))

        for w in ("depth", "epipolar"):
            cache(DETECTORS["disk"].named_weights[w], {"extractor": KF.DISK().state_dict()})
        for w in ("aliked-n16", "aliked-t16"):
            cache(DETECTORS["aliked"].named_weights[w], KF.ALIKED(w).state_dict())
        torch.save(KF.XFeatModel().state_dict(), root / "xfeat.pt")
        torch.save(KF.XFeatModel().state_dict(), hub_cache_dir() / "xfeat.pt")
        for name, make in [("KeyNet", lambda: KF.KeyNet(pretrained=False)), ("OriNet", lambda: KF.OriNet(False)),
                           ("HardNet", lambda: KF.HardNet(False))]:  # fmt: skip
            cache(_keynet_weights(False)[name], {"state_dict": make().state_dict()})
        cache(_keynet_weights(False)["AffNet"], {"state_dict": KF.LAFAffNetShapeEstimator(False).state_dict()})
        (root / "a").mkdir(), (root / "b").mkdir()
        _, ann = write_tiny_coco(root)
        shutil.copy(ann, root / "copy.json")
        for seed, name in ((0, "seg_a.pth"), (1, "seg_b.pth")):
            torch.manual_seed(seed)
            torch.save(LiteSegNet(len(LABELS)).state_dict(), root / name)
            preset = {k: v for k, v in LightGlue.features["disk"].items() if k != "weights"}
            torch.save(official_state(LightGlue(None, **preset)), root / f"lg_{name}")
        yield {
            "<xfeat file>": str(root / "xfeat.pt"), "<folder a>": root / "a", "<folder b>": root / "b",
            "<coco>": ann, "<coco copy>": root / "copy.json", "<segnet a>": str(root / "seg_a.pth"),
            "<segnet b>": str(root / "seg_b.pth"), "<lightglue a>": str(root / "lg_seg_a.pth"),
            "<lightglue b>": str(root / "lg_seg_b.pth"),
        }  # fmt: skip


def _features(name: str) -> tuple[type, dict[str, Any]]:
    base = {"detector": {"detector": TINY, "max_keypoints": 16}}.get(name, {"max_keypoints": 16})
    return FEATURE_METHODS[name], base


def _detector(name: str) -> tuple[type, dict[str, Any]]:
    return DETECTORS[name], {"tiny_cnn": {"width": 4}}.get(name, {})


def _mask(name: str) -> tuple[type, dict[str, Any]]:
    base = {
        "synthetic": {"avoid": ["person"]},
        "folder": {"root": "<folder a>", "classes": {"person": 15}, "avoid": ["person"]},
        "coco": {"annotations": "<coco>", "avoid": ["person"]},
        "background": {"frames": FRAMES, "avoid": []},
        "segnet": {"labels": LABELS, "weights": "<segnet a>"},
    }
    return MASK_SOURCES[name], base[name]


def _matcher(name: str) -> tuple[type, dict[str, Any]]:
    return {
        "mnn": (MutualNNMatcher, {}),
        "lightglue": (LightGlueMatcher, {"features": "disk", "weights": "<lightglue a>"}),
    }[name]


KINDS = {"features": (FEATURE_METHODS, _features), "detector": (DETECTORS, _detector), "mask": (MASK_SOURCES, _mask),
         "matcher": (MATCHERS, _matcher)}  # fmt: skip
CASES = [
    pytest.param(case, marks=pytest.mark.slow) if case == "detector:dedode_l" else case  # DeDoDe-L's VGG, 3 builds: 7 s
    for case in (f"{kind}:{name}" for kind, (registry, _) in KINDS.items() for name in sorted(registry))
]


def _resolved(value: Any, files: dict) -> Any:
    if isinstance(value, str) and value in files:
        return files[value]
    return LiteSegNet(len(LABELS)) if isinstance(value, str) and value == "<segnet module>" else value


def _build(case: str, files: dict, **change: Any) -> Identified:
    kind, name = case.split(":")
    cls, base = KINDS[kind][1](name)
    kwargs = {k: _resolved(v, files) for k, v in (base | change).items()}
    torch.manual_seed(0)  # the same random networks each time: only the changed argument differs
    return cls(**kwargs)


def _by_type(value: Any) -> list[Any]:
    if isinstance(value, bool):
        return [not value]
    if isinstance(value, int):
        return [value + 1, value + 2, value * 2]
    if isinstance(value, float):
        return [value * 2 if value else 0.5, value + 0.25]
    return []


@pytest.mark.parametrize("case", CASES)
def test_every_argument_enters_the_identity(case, files):
    base = _build(case, files)
    ident = base.identity()
    assert identity_json(ident) == identity_json(_build(case, files).identity())  # equal configs, equal identities
    assert ident["class"] == type(base).__qualname__
    args = [p for p in inspect.signature(type(base)).parameters.values() if p.kind is p.POSITIONAL_OR_KEYWORD]
    for p in args:
        key = (case, p.name)
        if p.name in base.identity_ignore:
            assert p.name == "device", f"{case}: only where a network runs may be left out, not {p.name}"
            continue
        if key in SAME:
            assert _build(case, files, **{p.name: SAME[key]}).identity() == ident, key
        if key in UNTESTED:
            continue
        candidates = ALTERNATIVES.get(key, []) + _by_type(base.identity_arguments()[p.name])
        assert candidates, f"{case}: give {p.name} another valid value in ALTERNATIVES"
        for value in candidates:
            try:
                other = _build(case, files, **{p.name: value})
            except (ValueError, RuntimeError):  # ConfigError and DataError are both
                continue
            assert other.identity() != ident, f"{case}: {p.name}={value!r} left the identity unchanged"
            break
        else:
            pytest.fail(f"{case}: none of {candidates!r} is a valid {p.name}")


def test_identities_hold_what_no_argument_does(files):
    det = _build("features:detector", files)
    assert len(det.identity()["weights_sha1"]) == 40 and det.identity()["descriptor"] == {"class": "NoDescriptor"}
    assert (
        _build("features:disk", files, weights="epipolar").identity()["weights_sha1"]
        != (_build("features:disk", files).identity()["weights_sha1"])
    )
    coco = _build("mask:coco", files).identity()
    assert coco["annotations"] == str(Path(files["<coco>"]).resolve()) and coco["classes"] == {"person": [1]}
    assert _build("mask:segnet", files).identity()["classes"] == {"person": 1}
    frames = _build("mask:background", files).identity_arguments()["frames"]  # a digest: no reference to the video
    assert frames["shape"] == list(FRAMES.shape) and len(frames["sha1"]) == 40
    torch.manual_seed(0)
    built = build_features({"name": "detector", "detector": TINY, "max_keypoints": 16})
    assert built.identity() == det.identity()  # through the registry or the constructor alike


def test_an_identity_is_derived_never_written_by_hand():
    root = REPO / "semavoid"
    written = sorted(
        str(p.relative_to(root)) for p in root.rglob("*.py") if re.search(r"\n    def identity\(self", p.read_text())
    )
    # the derived one, and the +SN filter's, which composes its method's (the plain adapter is its method's)
    assert written == ["features/semantic_filter.py", "identity.py"], written
