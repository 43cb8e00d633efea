"""load_detector, semavoid-detect (h5 layout, append/skip, bad files, EXIF, +SN), export (.pth strict into kornia,
.safetensors, ONNX parity) and the segmentation-network mask source."""

from __future__ import annotations

import importlib.util
import json

import cv2
import h5py
import numpy as np
import pytest
import torch
from skimage import data as skdata

import semavoid
from semavoid.detectors.export import export_onnx, export_state_dict
from semavoid.errors import ConfigError, DataError, MissingResourceError
from semavoid.eval.core.cache import FeatureCache
from semavoid.features.dense import DetectorFeatures
from semavoid.inference import detect_folder
from semavoid.io.images import list_images, read_rgb
from semavoid.masks import FolderMaskSource, SegNetMaskSource
from tests.conftest import run_cli


@pytest.fixture
def images(tmp_path):
    root = tmp_path / "in"
    (root / "sub").mkdir(parents=True)
    cv2.imwrite(str(root / "a.jpg"), cv2.cvtColor(skdata.astronaut(), cv2.COLOR_RGB2BGR))  # 512x512
    cv2.imwrite(str(root / "sub" / "gray.png"), skdata.camera()[:200, :300])  # grayscale, another size
    rgba = cv2.cvtColor(cv2.resize(skdata.coffee(), (300, 200)), cv2.COLOR_RGB2BGRA)
    cv2.imwrite(str(root / "rgba.png"), rgba)  # RGBA, same size as gray.png: batched together
    (root / "broken.jpg").write_bytes(b"\xff\xd8 not a jpeg")
    (root / "empty.png").write_bytes(b"")
    return root


def test_load_detector_from_names_checkpoints_exports_and_safetensors(tmp_path):
    teacher = semavoid.load_detector("demo-teacher")
    x = torch.rand(1, 3, 40, 48)
    assert isinstance(teacher, semavoid.TinyCNN) and not teacher.training
    files = export_state_dict(teacher, {"name": "tiny_cnn", "width": 16}, tmp_path / "exp" / "t")
    assert [p.suffix for p in files] == [".pth", ".safetensors", ".json"]
    for f in files[:2]:
        assert torch.allclose(semavoid.load_detector(f)(x), teacher(x))
    files[2].unlink()  # no sidecar: the architecture is inferred from the key layout
    assert torch.allclose(semavoid.load_detector(files[0])(x), teacher(x))
    kp, sc = semavoid.load_detector(files[1]).detect(x, 7)
    assert kp.shape == (1, 7, 2) and sc.shape == (1, 7)
    with pytest.raises(MissingResourceError, match="known: .*L-upright.*demo-teacher"):
        semavoid.load_detector("no-such-weights")
    with pytest.raises(DataError, match="do not fit"):
        semavoid.load_detector(files[0], detector={"name": "tiny_cnn", "width": 8})


@pytest.mark.slow
def test_dedode_export_loads_strictly_into_kornia(tmp_path):
    from kornia.feature.dedode.dedode_models import get_detector

    det = semavoid.build_detector({"name": "dedode_l"})
    files = export_state_dict(det, {"name": "dedode_l"}, tmp_path / "student")
    state = torch.load(files[0], weights_only=True)
    get_detector("L", torch.float32).load_state_dict(state, strict=True)
    from safetensors.torch import load_file

    assert set(load_file(str(files[1]))) == set(state)
    assert json.loads(files[2].read_text()) == {"name": "dedode_l"}
    if importlib.util.find_spec("onnxruntime"):  # measured: max abs diff 1.8e-7, 3.5 s on 2 CPU cores
        assert export_onnx(det, tmp_path / "student", (64, 96))["max_abs_diff"] < 1e-3


def test_onnx_matches_pytorch():
    pytest.importorskip("onnxruntime")
    det = semavoid.load_detector("demo-student")
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        report = export_onnx(det, f"{d}/student", (40, 56))
    assert report["max_abs_diff"] < 1e-4 and report["checked_shapes"] == [[1, 3, 40, 56], [2, 3, 56, 64]]


def test_detect_writes_the_hloc_layout_appends_and_skips_bad_files(images, tmp_path, caplog):
    method = DetectorFeatures(semavoid.load_detector("demo-teacher"), {"name": "sift"}, max_keypoints=100)
    out = tmp_path / "f.h5"
    items = list_images(images)
    assert [n for n, _ in items] == ["a.jpg", "broken.jpg", "empty.png", "rgba.png", "sub/gray.png"]
    report = detect_folder(method, items, out, overlay_dir=tmp_path / "ov", batch_size=4)
    assert report.written == 3 and sorted(report.unreadable) == ["broken.jpg", "empty.png"]
    with h5py.File(out) as f:
        g = f["sub"]["gray.png"]
        assert g["keypoints"].shape == (100, 2) and g["keypoints"].dtype == np.float32
        assert g["scores"].shape == (100,) and g["descriptors"].shape == (128, 100)
        assert g["descriptors"].dtype == np.float32 and list(g["image_size"][()]) == [300, 200]
        kp = g["keypoints"][()]
        assert kp[:, 0].max() < 300 and kp[:, 1].max() < 200  # original pixels
        first = f["a.jpg"]["keypoints"][()]
    assert (tmp_path / "ov" / "sub__gray.png.png").is_file()
    again = detect_folder(method, items, out)
    assert again.written == 0 and again.already_present == 3  # appended to, nothing redone
    with h5py.File(out) as f:
        assert np.array_equal(f["a.jpg"]["keypoints"][()], first)
    assert detect_folder(method, items, out, overwrite=True).written == 3


def test_exif_orientation_is_applied_alike_by_detect_eval_and_training(tmp_path):
    from PIL import Image

    from semavoid.data.folder import folder_records
    from semavoid.eval.hpatches import benchmark as bench_hpatches
    from semavoid.features import PlainExtractor
    from semavoid.io.images import file_source

    img = Image.fromarray(skdata.astronaut()[:100, :160])  # 160 wide, 100 high as stored
    exif = Image.Exif()
    exif[0x0112] = 6  # "rotate 90 CW to view"
    img.save(tmp_path / "r.jpg", exif=exif.tobytes())
    path = tmp_path / "r.jpg"
    assert read_rgb(path).shape == (160, 100, 3)
    assert np.array_equal(bench_hpatches.load_rgb(path), read_rgb(path))  # what semavoid-eval's benchmarks read
    assert (folder_records(tmp_path)[0]["height"], folder_records(tmp_path)[0]["width"]) == (160, 100)  # data=folder
    method = DetectorFeatures(semavoid.load_detector("demo-teacher"), None, max_keypoints=50)
    detect_folder(method, list_images(tmp_path), tmp_path / "d.h5")
    with FeatureCache(tmp_path / "e.h5", PlainExtractor(method)) as cache:
        evaluated = cache.get("r.jpg", lambda: bench_hpatches.load_rgb(path), {"source": file_source(path)})
    with h5py.File(tmp_path / "d.h5") as f:
        assert list(f["r.jpg"]["image_size"][()]) == [100, 160]
        np.testing.assert_allclose(f["r.jpg"]["keypoints"][()], evaluated.keypoints)  # the same pixels, the same points


def test_sn_filter_removes_every_keypoint_on_the_mask(images, tmp_path):
    labels = tmp_path / "labels"
    labels.mkdir()
    mask = np.zeros((512, 512), np.uint8)
    mask[50:450, 100:400] = 255
    cv2.imwrite(str(labels / "a.png"), mask)
    source = FolderMaskSource(labels, {"person": 255}, avoid=["person"])
    method = DetectorFeatures(semavoid.load_detector("demo-teacher"), None, max_keypoints=300)
    items = [it for it in list_images(images) if it[0] == "a.jpg"]
    detect_folder(method, items, tmp_path / "plain.h5")
    detect_folder(method, items, tmp_path / "sn.h5", mask_source=source)
    for name, expect_on in (("plain", True), ("sn", False)):
        with h5py.File(tmp_path / f"{name}.h5") as f:
            kp = np.rint(f["a.jpg"]["keypoints"][()]).astype(int)
        on = mask[kp[:, 1], kp[:, 0]] > 0
        assert on.any() == expect_on and len(kp) == 300
    # appending with another +SN mask source (or none) would mix features of other masks: refused
    other = FolderMaskSource(labels, {"person": 255}, avoid=["person"], dilate=4)
    for sn in (other, None):
        with pytest.raises(ConfigError, match="other settings"):
            detect_folder(method, items, tmp_path / "sn.h5", mask_source=sn)


def test_segnet_mask_source_runs_and_says_it_is_untrained():
    seg = SegNetMaskSource(["person", "car"])
    assert seg.untrained and "person" in seg.class_names
    image = skdata.astronaut()[:120, :160]
    m = seg({"name": "x", "height": 120, "width": 160, "image": image})
    assert m.shape == (120, 160) and m.dtype == bool
    with pytest.raises(ConfigError, match="valid"):
        SegNetMaskSource(["persn"])
    with pytest.raises(DataError, match="needs the image"):
        seg({"name": "x", "height": 2, "width": 2})

    # a torch module of your own, with its labels: everything it calls "person" is masked
    class AllPerson(torch.nn.Module):
        def forward(self, x):
            return torch.stack([torch.zeros_like(x[:, 0]), torch.ones_like(x[:, 0])], 1)

    mine = SegNetMaskSource(["person"], model=AllPerson(), labels=["background", "person"])
    assert not mine.untrained and mine({"name": "x", "height": 120, "width": 160, "image": image}).all()


@pytest.mark.slow
def test_detect_and_export_clis(images, tmp_path):
    out = tmp_path / "cli.h5"
    r = run_cli(["detector=demo-student", f"input={images}", f"output={out}", "max_keypoints=50",
                 f"hydra.run.dir={tmp_path / 'run'}"], tmp_path, exe="semavoid-detect")  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    assert "3 image(s) written, 0 already in the file, 2 unreadable: broken.jpg, empty.png" in r.stdout
    r = run_cli(
        ["detector=demo-student", f"input={tmp_path}/nothing", f"output={out}"], tmp_path, exe="semavoid-detect"
    )
    assert r.returncode == 2 and r.stderr.startswith("semavoid-detect: error: input not found")
    before = set(tmp_path.iterdir())
    r = run_cli(["checkpoint=demo-student", f"out={tmp_path / 'e' / 's'}", "onnx=false"], tmp_path,
                exe="semavoid-export")  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    assert (tmp_path / "e" / "s.safetensors").is_file() and json.loads(r.stdout)["spec"]["name"] == "tiny_cnn"
    assert set(tmp_path.iterdir()) - before == {tmp_path / "e"}  # no Hydra output folder, no log file
    r = run_cli(["export", "checkpoint=demo-student", "outt=x"], tmp_path)  # the spelling before semavoid-export
    assert r.returncode == 1 and "Key 'outt' not in 'ExportConfig'" in r.stderr
    r = run_cli(["checkpoint=demo-student"], tmp_path, exe="semavoid-export")
    assert r.returncode == 2 and r.stderr.startswith("semavoid-export: error: set out=...")
    r = run_cli(["--help"], tmp_path, exe="semavoid-export")
    assert all(f"\n{key}: " in r.stdout for key in ("checkpoint", "out", "onnx", "detector", "height", "width"))


def test_load_detector_takes_the_student_of_a_training_checkpoint(tmp_path, tiny_datamodule):
    import lightning as L

    spec = {"name": "tiny_cnn", "width": 4}
    module = semavoid.DistillationModule(
        semavoid.build_detector(spec), semavoid.build_detector(spec), student_init="scratch", student_spec=spec
    )
    trainer = L.Trainer(max_steps=1, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        enable_model_summary=False, limit_val_batches=0, default_root_dir=str(tmp_path))  # fmt: skip
    trainer.fit(module, datamodule=tiny_datamodule)
    trainer.save_checkpoint(tmp_path / "run.ckpt")
    x = torch.rand(1, 3, 32, 32)
    det = semavoid.load_detector(tmp_path / "run.ckpt")  # the architecture comes from the checkpoint's hparams
    assert torch.allclose(det(x), module.student.eval()(x))
    from semavoid.cli.export import ExportConfig, export

    report = export(ExportConfig(checkpoint=str(tmp_path / "run.ckpt"), out=str(tmp_path / "exp" / "s"), onnx=False))
    assert report["spec"] == spec and torch.allclose(
        semavoid.load_detector(tmp_path / "exp" / "s.safetensors")(x), det(x)
    )


def test_bad_weight_files_are_clear_errors(tmp_path):
    (tmp_path / "bad.safetensors").write_bytes(b"\x00" * 20)
    with pytest.raises(DataError, match="cannot read"):
        semavoid.load_detector(tmp_path / "bad.safetensors")
    export_state_dict(semavoid.load_detector("demo-teacher"), {"name": "tiny_cnn"}, tmp_path / "t")
    (tmp_path / "t.json").write_text("{not json")
    with pytest.raises(DataError, match="not valid JSON"):
        semavoid.load_detector(tmp_path / "t.pth")


def test_appending_with_another_detector_is_refused(images, tmp_path):
    items = [it for it in list_images(images) if it[0] == "a.jpg"]
    out = tmp_path / "f.h5"
    detect_folder(DetectorFeatures(semavoid.load_detector("demo-teacher"), None, max_keypoints=20), items, out)
    other = DetectorFeatures(semavoid.load_detector("demo-student"), None, max_keypoints=20)
    with pytest.raises(ConfigError, match="holds features extracted with other settings"):
        detect_folder(other, items, out)
    assert detect_folder(other, items, out, overwrite=True).written == 1
