"""End-to-end benchmark runs on folders the tests write (HPatches from real photos, VOC, COCO, the demo's scenes)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf
from skimage import data as skdata

import semavoid.conf
from semavoid.cli.evaluate import evaluate
from semavoid.errors import ConfigError, DataError, MissingResourceError
from semavoid.eval.core.registry import benchmark_config, get_benchmark
from semavoid.eval.hpatches.benchmark import _sequences
from semavoid.eval.hpatches.sequences import D2NET_EXCLUDED, HPATCHES_SEQUENCES
from semavoid.features import build_features
from tests.conftest import compose_eval, run_cli
from tests.fixtures.coco import write_tiny_coco
from tests.fixtures.eval import write_hpatches, write_voc

SYNTH = ["+benchmark=avoidance", "benchmark.source=synthetic", "benchmark.num_images=32", "benchmark.ks=[16,64,256]"]


@pytest.fixture(scope="module")
def hpatches_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("hpatches")
    write_hpatches(root)
    return root


FEATURES = sorted(p.stem for p in (Path(semavoid.conf.__file__).parent / "features").glob("*.yaml"))


# the features configs that build offline, and those that need weights a fresh machine does not have
WEIGHT_FREE = ["demo_student", "demo_teacher", "orb", "sift"]
NOT_CACHED = (MissingResourceError, "are not cached and could not be downloaded")  # the message names the file
NEED_WEIGHTS = {
    "aliked": NOT_CACHED,
    "dedode": NOT_CACHED,
    "disk": NOT_CACHED,
    "keynet": NOT_CACHED,
    "misanthrope": (ConfigError, r"features\.detector\.weights="),  # a trained student: no published file
    "superpoint": NOT_CACHED,
    "xfeat": NOT_CACHED,
}


def test_every_features_config_is_either_weight_free_or_says_which_weights_it_needs():
    assert sorted([*WEIGHT_FREE, *NEED_WEIGHTS]) == FEATURES


@pytest.mark.parametrize("name", WEIGHT_FREE)
def test_weight_free_features_configs_build_and_extract_features(name, tmp_path):
    cfg = compose_eval(["+benchmark=hpatches", f"features={name}"], str(tmp_path))
    spec = OmegaConf.to_container(cfg.features, resolve=True)
    assert spec["max_keypoints"] == 5000
    features = build_features(spec).extract(skdata.astronaut()[:128, 160:288].copy())
    assert 0 < len(features) <= 5000 and features.descriptors.shape[1] == len(features)
    assert ((features.keypoints >= 0) & (features.keypoints <= 127)).all()


def _offline(url, *args, **kwargs):
    raise OSError(f"no network in this test: {url}")


@pytest.mark.parametrize("name", sorted(NEED_WEIGHTS))
def test_features_configs_without_their_weights_fail_saying_what_is_missing(name, tmp_path, monkeypatch):
    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(tmp_path / "hub"))  # an empty weight cache
    monkeypatch.setattr(torch.hub, "load_state_dict_from_url", _offline)
    cfg = compose_eval(["+benchmark=hpatches", f"features={name}"], str(tmp_path))
    spec = OmegaConf.to_container(cfg.features, resolve=True)
    assert spec["max_keypoints"] == 5000
    error, message = NEED_WEIGHTS[name]
    with pytest.raises(error, match=message):
        build_features(spec)


@pytest.mark.parametrize("name", ["avoidance", "hpatches", "imc2021_paper", "privacy", "relpose", "wildslam"])
def test_every_benchmark_config_composes_and_validates(name, tmp_path):
    cfg = compose_eval([f"+benchmark={name}"], str(tmp_path))
    conf = benchmark_config(get_benchmark(cfg.benchmark.name), OmegaConf.to_container(cfg.benchmark, resolve=True))
    assert OmegaConf.to_container(cfg.features, resolve=True)["max_keypoints"] == conf.max_keypoints


def test_hpatches_sequence_lists_are_the_release_and_d2nets_108():
    assert len(HPATCHES_SEQUENCES) == len(set(HPATCHES_SEQUENCES)) == 116
    assert sum(s.startswith("i_") for s in HPATCHES_SEQUENCES) == 57
    assert len(D2NET_EXCLUDED) == 8 and set(D2NET_EXCLUDED) < set(HPATCHES_SEQUENCES)
    kept = set(HPATCHES_SEQUENCES) - set(D2NET_EXCLUDED)
    assert len(kept) == 108 and sum(s.startswith("i_") for s in kept) == 52


def test_hpatches_default_is_every_sequence_and_d2net108_drops_the_eight(tmp_path, caplog):
    for name in ["i_coffee", "v_astronaut", "v_talent", "i_dc", "i_pencils"]:
        (tmp_path / name).mkdir()
    (tmp_path / "notes.txt").write_text("not a sequence")
    cfg = compose_eval(["+benchmark=hpatches", f"benchmark.root={tmp_path}"], str(tmp_path / "out"))
    conf = benchmark_config(get_benchmark("hpatches"), OmegaConf.to_container(cfg.benchmark, resolve=True))
    assert conf.sequences == "all"  # the paper's 116: its MHA values are multiples of 1/580
    with caplog.at_level("WARNING", logger="semavoid.eval"):
        assert _sequences(conf) == ["i_coffee", "i_dc", "i_pencils", "v_astronaut", "v_talent"]
    assert "113 of the release are missing" in caplog.text  # a partial download is named, not hidden
    conf.sequences = "d2net108"
    assert _sequences(conf) == ["i_coffee", "v_astronaut"]
    conf.exclude = ["v_astronaut"]
    assert _sequences(conf) == ["i_coffee"]
    conf.sequences = ["v_talent", "i_dc"]  # an explicit list, in its order
    assert _sequences(conf) == ["v_talent", "i_dc"]
    conf.sequences = "d2net"
    with pytest.raises(ConfigError, match=r"one of \['all', 'd2net108'\] or a list"):
        _sequences(conf)


def test_hpatches_sift_on_warped_photos(hpatches_root, tmp_path, caplog):
    over = ["+benchmark=hpatches", "features=sift", f"benchmark.root={hpatches_root}"]  # default: every sequence
    res = evaluate(compose_eval(over, str(tmp_path)))["SIFT"]
    # measured: mma@1/3/5 = 0.948/0.960/0.964, mha@1/3/5 = 1.0 (10 pairs, SIFT 5000 keypoints)
    assert res["pairs"] == 10 and res["mma@3"] > 0.9 and res["mha@5"] >= 0.9
    assert res["mma@1"] <= res["mma@3"] <= res["mma@5"]
    assert {"mma@3/i", "mma@3/v", "mha@5/i", "mha@5/v"} <= set(res)
    for f in ("results.json", "items.csv", "mma.png", "mha.png", "features.h5"):
        assert (tmp_path / f).is_file(), f
    assert json.loads((tmp_path / "results.json").read_text()) == res
    assert json.loads((tmp_path / "info.json").read_text())["sequence_set"] == "all"
    # re-evaluation reads the cache; a fresh extraction gives the same numbers
    with caplog.at_level("INFO", logger="semavoid.eval"):
        assert evaluate(compose_eval(over, str(tmp_path)))["SIFT"] == res
    assert "features: 0 extracted, 12 reused from cache" in caplog.text
    assert evaluate(compose_eval([*over, "cache=overwrite"], str(tmp_path)))["SIFT"] == res


def test_hpatches_missing_data_is_a_clear_error(hpatches_root, tmp_path):
    listed = "benchmark.sequences=[i_coffee,v_wall,i_dc]"
    with pytest.raises(MissingResourceError, match="2 of 3 listed HPatches sequences are missing"):
        evaluate(compose_eval(["+benchmark=hpatches", f"benchmark.root={hpatches_root}", listed], str(tmp_path)))
    with pytest.raises(MissingResourceError, match="hpatches-sequences-release.tar.gz"):
        evaluate(compose_eval(["+benchmark=hpatches", f"benchmark.root={tmp_path}/nope"], str(tmp_path)))
    with pytest.raises(ConfigError, match=r"unknown option\(s\) \['treshold'\]"):
        evaluate(compose_eval(["+benchmark=hpatches", "+benchmark.treshold=3"], str(tmp_path)))
    with pytest.raises(ConfigError, match=r"choose a benchmark"):
        evaluate(compose_eval([], str(tmp_path)))


@pytest.mark.slow
def test_cli_runs_hpatches_with_orb_and_reports_errors_in_one_line(hpatches_root, tmp_path):
    out = tmp_path / "out"
    args = ["+benchmark=hpatches", "features=orb", f"benchmark.root={hpatches_root}", "benchmark.sequences=d2net108"]
    r = run_cli([*args, f"hydra.run.dir={out}"], tmp_path, exe="semavoid-eval")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "| ORB |" in r.stdout and (out / "results.json").is_file()
    r = run_cli(
        ["+benchmark=hpatches", f"benchmark.root={tmp_path}/none", f"hydra.run.dir={out}2"],
        tmp_path,
        exe="semavoid-eval",
    )
    assert r.returncode == 2 and r.stderr.strip().startswith("semavoid-eval: error: HPatches not found")
    assert "Traceback" not in r.stderr
    r = run_cli(
        [*args, "compare=[sift,orb]", "features.max_keypoints=10", f"hydra.run.dir={out}3"],
        tmp_path,
        exe="semavoid-eval",
    )
    assert r.returncode == 2 and "compare ignores ['features=orb', 'features.max_keypoints=10']" in r.stderr


@pytest.mark.slow
def test_avoidance_on_the_demo_scenes_shows_the_demo_gap(tmp_path):
    cmp = "compare=[demo_teacher,demo_teacher+SN,demo_student]"
    res = evaluate(compose_eval([*SYNTH, cmp], str(tmp_path)))
    teacher, sn, student = res["demo-teacher"], res["demo-teacher+SN(oracle)"], res["demo-student"]
    # measured on these 28 images: teacher 12.3 % at k=64, student 0.00 %, +SN 0.00 %
    assert teacher["on_mask@64"] > 0.08
    assert student["on_mask@64"] < teacher["on_mask@64"] / 10
    assert sn["on_mask@16"] == sn["on_mask@64"] == sn["on_mask@256"] == 0.0
    # the paper's +SN (filter): the teacher's top-k less those on the mask, at every k of the curve
    assert teacher["keypoints@256"] == 256
    for k in (16, 64, 256):
        assert sn[f"keypoints@{k}"] == pytest.approx(teacher[f"keypoints@{k}"] - teacher[f"count_on_mask@{k}"])
    table = (tmp_path / "comparison.md").read_text()
    assert "| demo-teacher+SN(oracle) | **0.00** |" in table
    for f in ("on_mask.png", "count_on_mask.png", "comparison.json", "demo-student/results.json"):
        assert (tmp_path / f).is_file(), f


def test_avoidance_needs_the_budget_and_known_classes(tmp_path):
    with pytest.raises(ConfigError, match="set benchmark.max_keypoints=256"):
        evaluate(compose_eval([*SYNTH, "features=demo_teacher", "features.max_keypoints=100"], str(tmp_path)))
    with pytest.raises(ConfigError, match="valid: .*person"):
        evaluate(compose_eval([*SYNTH, "benchmark.classes=[persn]"], str(tmp_path)))
    with pytest.raises(ConfigError, match=r"min_fraction must be in \[0, 1\]"):
        evaluate(compose_eval([*SYNTH, "benchmark.min_fraction=2"], str(tmp_path)))


def test_avoidance_on_voc_keeps_images_with_enough_class_pixels(tmp_path):
    fractions = write_voc(tmp_path / "voc")
    over = ["+benchmark=avoidance", f"benchmark.root={tmp_path / 'voc'}", "benchmark.ks=[10,100]", "features=sift"]
    res = evaluate(compose_eval(over, str(tmp_path / "out")))["SIFT"]
    assert res["images"] == sum(f >= 0.01 for f in fractions.values()) == 1
    with pytest.raises(ConfigError, match="unknown VOC class.*tvmonitor"):
        evaluate(compose_eval([*over, "benchmark.classes=[people]"], str(tmp_path / "out2")))
    with pytest.raises(MissingResourceError, match="VOCtrainval_11-May-2012.tar"):
        evaluate(compose_eval([*over[:-1], f"benchmark.root={tmp_path}"], str(tmp_path / "out3")))


def test_avoidance_on_coco_counts_unreadable_images(tmp_path):
    images, ann = write_tiny_coco(tmp_path)
    over = [
        "+benchmark=avoidance",
        "benchmark.source=coco",
        f"benchmark.root={images}",
        f"benchmark.annotations={ann}",
        "benchmark.ks=[5,20]",
        "features=demo_teacher",
    ]
    res = evaluate(compose_eval(over, str(tmp_path / "out")))["demo-teacher"]
    assert res["images"] == 4 and res["images_skipped"] == 2  # corrupt.jpg and empty.jpg
    info = json.loads((tmp_path / "out" / "info.json").read_text())
    assert sorted(info["skipped"]) == ["corrupt.jpg", "empty.jpg"]
    with pytest.raises(DataError, match="no image of the coco data has >= 90%"):
        evaluate(compose_eval([*over, "benchmark.min_fraction=0.9"], str(tmp_path / "o2")))


def test_a_bad_sn_mask_source_is_our_error_not_a_hydra_traceback(tmp_path):
    masks = (
        "{_target_: semavoid.masks.FolderMaskSource, root: "
        + str(tmp_path / "nope")
        + ", classes: {person: 1}, avoid: [person]}"
    )
    over = [*SYNTH, "features=demo_teacher", "sn=true", f"semantic_filter.masks={masks}"]
    with pytest.raises(MissingResourceError, match="mask folder not found"):
        evaluate(compose_eval(over, str(tmp_path / "out")))
