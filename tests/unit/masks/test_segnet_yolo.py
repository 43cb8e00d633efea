"""The ultralytics back-end of the +SN mask source, on YOLOv8n-seg built from its architecture file (no weights).

Needs ultralytics, in the environment or in ``.extras/`` (the README's test command installs it there). On a CPU
torch that torchvision wheel's compiled ops do not load, so these tests run with ``cpu_nms_fallback=True``.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
import skimage.data as skdata
import torch

from semavoid.errors import MissingResourceError
from semavoid.features.dense import DetectorFeatures
from semavoid.inference import detect_folder, list_images
from semavoid.masks import SegNetMaskSource
from semavoid.masks.yolo import ensure_torchvision
from tests.conftest import has_extra, run_cli

pytestmark = [
    pytest.mark.skipif(not has_extra("ultralytics"), reason="ultralytics not installed (see requirements-extras.txt)"),
    pytest.mark.usefixtures("extras"),
]

# an untrained YOLO's class scores sit near the prior its head is initialised with (about 1e-4 to 2e-4)
LOW_CONF = 1e-4


def yolo(avoid=("person",)) -> SegNetMaskSource:
    torch.manual_seed(0)  # the untrained network's weights, so its masks are the same in every test
    return SegNetMaskSource(
        list(avoid), backend="ultralytics", model="yolov8n-seg.yaml", confidence=LOW_CONF, cpu_nms_fallback=True
    )


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    import cv2

    root = tmp_path_factory.mktemp("photos")
    cv2.imwrite(str(root / "astronaut.png"), skdata.astronaut()[:300, :440, ::-1])  # not square, not /32
    cv2.imwrite(str(root / "coffee.png"), skdata.coffee()[..., ::-1])
    return root


def test_yolov8_seg_built_from_its_config_gives_image_sized_masks_and_says_it_is_untrained():
    seg = yolo(["person", "car"])
    assert seg.untrained and seg.net.untrained
    assert len(seg.class_names) == 80 and seg.class_names[:3] == ("person", "bicycle", "car")  # COCO's, not "0".."79"
    image = skdata.astronaut()[:300, :440]
    m = seg({"name": "a", "height": 300, "width": 440, "image": image})
    assert m.shape == (300, 440) and m.dtype == bool and m.any()
    assert np.array_equal(m, seg({"name": "a", "height": 300, "width": 440, "image": image}))  # eval mode


def test_sn_with_yolo_masks_removes_every_keypoint_on_them(photos, tmp_path):
    seg = yolo()
    method = DetectorFeatures("demo-teacher", None, max_keypoints=64)
    items = list_images(photos)
    detect_folder(method, items, tmp_path / "sn.h5", mask_source=seg)
    with h5py.File(tmp_path / "sn.h5") as f:
        for name, path in items:
            import cv2

            image = cv2.imread(str(path))[..., ::-1]
            mask = seg({"name": name, "height": image.shape[0], "width": image.shape[1], "image": image})
            kp = np.rint(f[name]["keypoints"][()]).astype(int)
            assert mask.any() and len(kp) > 0
            assert not mask[kp[:, 1], kp[:, 0]].any(), name


@pytest.mark.slow
def test_detect_cli_with_a_yolo_sn_says_the_masks_come_from_an_untrained_network(photos, tmp_path, extras):
    sn = ("sn={_target_:semavoid.masks.SegNetMaskSource,backend:ultralytics,model:yolov8n-seg.yaml,"
          f"avoid:[person],confidence:{LOW_CONF},cpu_nms_fallback:true}}")  # fmt: skip
    r = run_cli(["detector=demo-student", f"input={photos}", f"output={tmp_path / 'f.h5'}", "max_keypoints=32", sn,
                 f"hydra.run.dir={tmp_path / 'run'}"], tmp_path, exe="semavoid-detect", env_extra=extras)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    assert "UNTRAINED segmentation network" in r.stdout + r.stderr
    assert "2 image(s) written" in r.stdout


def test_a_torchvision_without_its_compiled_ops_is_explained_not_a_traceback():
    from semavoid._torchvision import compiled_ops_missing

    ensure_torchvision(cpu_nms_fallback=True)  # imports torchvision if nothing has yet
    if not compiled_ops_missing():
        pytest.skip("this torchvision's compiled ops load: nothing to explain")
    with pytest.raises(MissingResourceError, match="does not match this torch build"):
        SegNetMaskSource(["person"], backend="ultralytics", model="yolov8n-seg.yaml")


def test_missing_yolo_weights_are_a_clear_error(tmp_path):
    with pytest.raises(MissingResourceError, match="not found"):
        SegNetMaskSource(["person"], backend="ultralytics", model=str(tmp_path / "yolov8n-seg.pt"))


def test_privacy_yolo_probe_and_yolo_boxed_reid_run_with_an_untrained_detector(tmp_path, caplog):
    import cv2

    from semavoid.cli.evaluate import evaluate
    from tests.conftest import compose_eval
    from tests.fixtures.eval import write_prw

    write_prw(tmp_path / "PRW")
    attack = tmp_path / "attack"
    attack.mkdir()
    for j in range(4):
        cv2.imwrite(str(attack / f"{j}.png"), np.ascontiguousarray(np.rot90(skdata.chelsea(), j)[..., ::-1]))
    over = [
        "+benchmark=privacy", "features=demo_teacher", "features.descriptor={name: patch, size: 3}",
        "benchmark.source=prw", f"benchmark.prw_root={tmp_path / 'PRW'}", f"benchmark.attack_images={attack}",
        "benchmark.size=64", "benchmark.num_audit=2", "benchmark.steps=3", "benchmark.base_channels=8",
        "benchmark.depth=2", "benchmark.budgets={lkt: 0.05}", "benchmark.probes=[yolo,reid]",
        "benchmark.reid.backend=torch", "benchmark.reid.model=null", "benchmark.reid.boxes=[gt,yolo]",
        "benchmark.yolo_weights=yolov8n.yaml", "benchmark.cpu_nms_fallback=true",
    ]  # fmt: skip
    with caplog.at_level("WARNING"):
        res = evaluate(compose_eval(over, str(tmp_path / "out")))
    m = next(iter(res.values()))
    assert {"yolo_recall_original@lkt", "yolo_precision_inversion@lkt", "reid_yolo_rank1_inversion@lkt",
            "reid_gt_rank1_original@lkt"} <= set(m)  # fmt: skip
    assert m["reid_gt_rank1_original@lkt"] == 100.0
    # an untrained detector finds no person at confidence 0.25: every YOLO-boxed query is "not found"
    assert m["reid_yolo_queries_not_found_original@lkt"] == m["reid_yolo_queries_original@lkt"] == 6
    assert "UNTRAINED" in caplog.text
