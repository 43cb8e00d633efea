"""The Misanthrope recipe end to end on a tiny COCO fixture: DeDoDe-L teacher/student, export into kornia."""

from __future__ import annotations

import json

import kornia
import pytest
import torch

from semavoid.cli.train import train
from semavoid.detectors import build_detector
from semavoid.errors import ConfigError
from tests.conftest import compose_config, run_cli
from tests.fixtures.coco import write_tiny_coco


@pytest.fixture
def dedode_weights(tmp_path):
    """A randomly initialised DeDoDe-L detector saved in the official dedode_detector_L.pth key layout."""
    path = tmp_path / "dedode_detector_L.pth"
    torch.save(build_detector({"name": "dedode_l"}).net.state_dict(), path)
    return path


def coco_overrides(images, ann):
    return [
        f"data.root={images}",
        f"data.annotations={ann}",
        f"data.val_root={images}",
        f"data.val_annotations={ann}",
        "data.num_workers=0",
    ]


@pytest.mark.slow
def test_misanthrope_recipe_trains_on_tiny_coco_and_exports_into_kornia(tmp_path, dedode_weights):
    images, ann = write_tiny_coco(tmp_path)
    out = tmp_path / "run"
    cfg = compose_config(
        [
            "+recipe=misanthrope_dedode",
            *coco_overrides(images, ann),
            f"teacher.weights={dedode_weights}",
            "data.size=32",
            "data.batch_size=2",
            "trainer=default",
            "trainer.accelerator=cpu",
            "trainer.precision=32",
            "trainer.max_steps=2",
            "trainer.val_check_interval=1",
            "trainer.limit_val_batches=1",
            "trainer.enable_progress_bar=false",
            "metrics.ks=[8,16]",
            "metrics.k=8",
        ],
        str(out),
    )
    summary = train(cfg)
    assert summary["global_step"] == 2 and summary["avoid"] == ["person"]
    saved = json.loads((out / "summary.json").read_text())
    assert saved["teacher_on_mask"] is not None
    state = torch.load(out / "student.pt", weights_only=True)
    upstream = kornia.feature.DeDoDe(detector_model="L", descriptor_model="B").detector
    upstream.load_state_dict(state)  # strict: the exported student is kornia's own layout
    trained = build_detector({"name": "dedode_l", "weights": str(out / "student.pt")})
    x = torch.rand(1, 3, 28, 28)  # a multiple of 14: no padding on either side
    with torch.no_grad():
        assert torch.allclose(trained(x), upstream((x - trained._mean) / trained._std), atol=1e-5)


@pytest.mark.slow
def test_offline_without_weights_or_coco_fails_with_one_readable_line(tmp_path):
    res = run_cli(
        ["+recipe=misanthrope_dedode", "trainer=default", f"hydra.run.dir={tmp_path}/run"],
        cwd=tmp_path,
        env_extra={"COCO_ROOT": str(tmp_path / "no_coco"), "TORCH_HOME": str(tmp_path / "torch")},
    )
    assert res.returncode == 2, res.stderr[-2000:]
    assert "semavoid: error:" in res.stderr and "Traceback" not in res.stderr
    # the weights are checked first: the message names the file, a URL and the cache folder to drop it into
    assert "dedode_detector_L.pth" in res.stderr and "https://" in res.stderr
    assert str(tmp_path / "torch" / "hub" / "checkpoints") in res.stderr


@pytest.mark.slow
def test_offline_without_coco_fails_with_one_readable_line(tmp_path, dedode_weights):
    res = run_cli(
        [
            "+recipe=misanthrope_dedode",
            "trainer=default",
            f"teacher.weights={dedode_weights}",
            f"hydra.run.dir={tmp_path}/run",
        ],
        cwd=tmp_path,
        env_extra={"COCO_ROOT": str(tmp_path / "no_coco")},
    )
    assert res.returncode == 2, res.stderr[-2000:]
    assert "semavoid: error:" in res.stderr and "Traceback" not in res.stderr
    assert "no_coco" in res.stderr and "cocodataset.org" in res.stderr


@pytest.mark.slow
def test_missing_teacher_weights_fail_with_one_readable_line(tmp_path):
    images, ann = write_tiny_coco(tmp_path)
    res = run_cli(
        [
            "+recipe=misanthrope_dedode",
            *coco_overrides(images, ann),
            "trainer=default",
            "teacher.weights=/nonexistent/dedode_detector_L.pth",
            f"hydra.run.dir={tmp_path}/run",
        ],
        cwd=tmp_path,
    )
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "dedode_detector_L.pth" in res.stderr and "known: L-C4, L-C4-v2, L-SO2, L-upright" in res.stderr


def test_gpu_recipe_on_a_cpu_machine_says_how_to_run_on_cpu(tmp_path, monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    cfg = compose_config(["+recipe=misanthrope_dedode"], str(tmp_path))
    with pytest.raises(ConfigError, match="trainer=default"):
        train(cfg)


def test_an_unwritable_output_directory_fails_before_training(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")  # root ignores chmod; a path under a regular file is unwritable for anyone
    cfg = compose_config(["+recipe=demo"], str(blocker / "run"))
    with pytest.raises(ConfigError, match="cannot write to the output directory"):
        train(cfg)
