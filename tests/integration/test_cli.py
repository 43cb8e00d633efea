"""The Hydra CLI: every recipe composes and validates, failures are loud, and a real (tiny) run works."""

import json
import subprocess
import sys
import zipfile

import pytest
from hydra.errors import ConfigCompositionException
from hydra.utils import instantiate
from lightning.pytorch import Callback
from lightning.pytorch.loggers import Logger
from omegaconf import OmegaConf

from semavoid.config import parse_train_config
from semavoid.detectors import Detector, build_detector
from semavoid.detectors.registry import detector_spec_without_weights
from semavoid.errors import ConfigError
from tests.conftest import REPO, TINY_TRAIN, compose_config, run_cli

RECIPES = sorted(p.stem for p in (REPO / "recipes").glob("*.yaml"))


def test_recipes_folder_is_the_packaged_recipe_group():
    assert (REPO / "recipes").resolve() == (REPO / "semavoid" / "conf" / "recipe").resolve()
    assert "demo" in RECIPES


def _leaves(tree: dict, prefix: str = ""):
    for key, value in tree.items():
        if isinstance(value, dict) and value:
            yield from _leaves(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


@pytest.mark.parametrize("recipe", RECIPES)
def test_every_recipe_composes_and_validates(recipe, tmp_path):
    cfg = compose_config([f"+recipe={recipe}"], str(tmp_path))
    parse_train_config(cfg)
    OmegaConf.to_container(cfg, resolve=True)
    # every value the recipe file sets is in the composed config (not overridden by a default composed after it)
    own = OmegaConf.to_container(OmegaConf.load(REPO / "recipes" / f"{recipe}.yaml"), resolve=False)
    own.pop("defaults", None)
    own.pop("hydra", None)  # Hydra's own settings (demo_shared's sweep), not in the composed job config
    composed = OmegaConf.to_container(cfg, resolve=False)
    for key, value in _leaves(own):
        node = composed
        for part in key.split("."):
            node = node[part]
        assert node == value, f"{recipe}: {key} is {node!r}, the recipe says {value!r}"
    # callbacks, logger and both detectors (without downloading weights) build from what the recipe says
    assert all(isinstance(instantiate(node), Callback) for node in cfg.callbacks.values())
    assert isinstance(instantiate(cfg.logger), Logger)
    teacher = build_detector(detector_spec_without_weights(OmegaConf.to_container(cfg.teacher, resolve=True)))
    student = build_detector(OmegaConf.to_container(cfg.student.detector, resolve=True), load_weights=False)
    assert isinstance(teacher, Detector) and isinstance(student, Detector)


def test_slurm_launcher_config_composes_without_submitting(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    from hydra import compose, initialize_config_module

    with initialize_config_module("semavoid.conf", version_base="1.3"):
        cfg = compose(
            "config",
            overrides=["+recipe=misanthrope_dedode", "hydra/launcher=slurm", f"paths.output_dir={tmp_path}"],
            return_hydra_config=True,
        )
    launcher = cfg.hydra.launcher
    assert launcher._target_.endswith("SlurmLauncher") and launcher.gpus_per_node == 1
    assert launcher.name == "semavoid_misanthrope_dedode"


def test_typo_in_a_section_fails_with_the_valid_keys(tmp_path):
    cfg = compose_config(["+loss.mass_wieght=1"], str(tmp_path))
    with pytest.raises(ConfigError, match="mass_wieght"):
        parse_train_config(cfg)
    cfg = compose_config(["+trainer.max_stepz=1"], str(tmp_path))
    with pytest.raises(ConfigError, match="max_stepz"):
        parse_train_config(cfg)
    cfg = compose_config(["+data.avod=[car]"], str(tmp_path))
    with pytest.raises(ConfigError, match="avod"):
        parse_train_config(cfg)
    bad = {
        "+callbacks.overlays.every_n_validation=2": "every_n_validation",
        "+summary.max_batchez=3": "max_batchez",
        "optim.plateau_factor=1": "plateau_factor",
        "metrics.nms=4": "nms must be odd",
        "loss.preserve_weight=-1": "preserve_weight must be >= 0",
        "loss.preserve_keypoints=-3": "preserve_keypoints must be null",
        "loss.peak_keypoints=0": "peak_keypoints must be an integer >= 1",
        "loss.peak_margin=-0.5": "peak_margin must be >= 0",
    }
    for override, message in bad.items():
        with pytest.raises(ConfigError, match=message):
            parse_train_config(compose_config([override], str(tmp_path)))


@pytest.mark.slow
def test_unknown_recipe_fails_loudly(tmp_path):
    res = run_cli(["+recipe=does_not_exist", f"hydra.run.dir={tmp_path}/run"], cwd=tmp_path)
    assert res.returncode != 0 and "recipe/does_not_exist" in res.stderr
    assert not (tmp_path / "run" / "summary.json").exists()


@pytest.mark.slow
def test_unknown_class_fails_with_one_readable_line(tmp_path):
    res = run_cli(["+recipe=demo", "data.avoid=[pedestrian]", f"hydra.run.dir={tmp_path}/run"], cwd=tmp_path)
    assert res.returncode == 2
    assert "semavoid: error: unknown class name(s) ['pedestrian']" in res.stderr and "Traceback" not in res.stderr


@pytest.mark.slow
def test_demo_cli_runs_end_to_end_outside_the_repo(tmp_path):
    out = tmp_path / "run"
    res = run_cli(["+recipe=demo", *TINY_TRAIN, f"hydra.run.dir={out}", "seed=7"], cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert {"k", "teacher_on_mask", "student_on_mask", "kept_unmasked", "avoid"} <= set(summary)
    assert summary["seed"] == 7 and summary["avoid"] == ["person"] and summary["global_step"] == 4
    for f in ("avoidance_curve.png", "overlays.png", "student.pt", "checkpoints/last.ckpt", "csv/metrics.csv"):
        assert (out / f).is_file(), f
    assert "teacher on mask" in res.stdout

    # resume from the last checkpoint (loaded with weights_only=True): the step count continues
    resumed = tmp_path / "resumed"
    ckpt = out / "checkpoints" / "last.ckpt"
    res = run_cli(
        ["+recipe=demo", *TINY_TRAIN, "trainer.max_steps=6", f"ckpt_path={ckpt}", f"hydra.run.dir={resumed}", "seed=7"],
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    assert json.loads((resumed / "summary.json").read_text())["global_step"] == 6


@pytest.mark.slow
def test_resuming_from_a_pickled_checkpoint_is_refused_and_runs_no_code(tmp_path):
    import pickle

    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    evil = tmp_path / "evil.ckpt"
    evil.write_bytes(pickle.dumps({"state_dict": {}, "payload": Evil()}))
    res = run_cli(["+recipe=demo", *TINY_TRAIN, f"ckpt_path={evil}", f"hydra.run.dir={tmp_path}/run"], cwd=tmp_path)
    assert res.returncode == 2 and "refusing to resume" in res.stderr and "Traceback" not in res.stderr
    assert not marker.exists()


@pytest.mark.slow
def test_multirun_sweeps_two_values(tmp_path):
    sweep = tmp_path / "sweep"
    res = run_cli(
        [
            "-m",
            "+recipe=demo",
            *TINY_TRAIN,
            "trainer.max_steps=2",
            "data.avoid=[person],[car]",
            f"hydra.sweep.dir={sweep}",
        ],
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    avoids = sorted(json.loads((sweep / str(i) / "summary.json").read_text())["avoid"][0] for i in (0, 1))
    assert avoids == ["car", "person"]


@pytest.mark.slow
def test_wheel_ships_configs_and_recipes(tmp_path):
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path),
            str(REPO),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    names = zipfile.ZipFile(next(tmp_path.glob("semavoid-*.whl"))).namelist()
    for needed in (
        "semavoid/conf/config.yaml",
        "semavoid/conf/recipe/demo.yaml",
        "semavoid/conf/__init__.py",
        "semavoid/assets/demo_teacher.pt",
        "semavoid/conf/hydra/launcher/slurm.yaml",
    ):
        assert needed in names, needed


@pytest.mark.slow
def test_missing_resume_checkpoint_fails_before_training(tmp_path):
    res = run_cli(["+recipe=demo", "ckpt_path=last", f"hydra.run.dir={tmp_path}/run"], cwd=tmp_path)
    assert res.returncode == 2 and "checkpoint to resume from not found" in res.stderr
    assert "hydra.run.dir" in res.stderr and "Traceback" not in res.stderr


def test_errors_from_loader_workers_are_reported_by_their_last_line():
    from semavoid.cli.common import one_line as _one_line
    from semavoid.errors import DataError

    exc = DataError(
        "Caught DataError in DataLoader worker process 0.\nOriginal Traceback (most recent call last):\n"
        '  File "x.py", line 1, in f\nsemavoid.errors.DataError: none of the 3 COCO images under /d can be read'
    )
    assert _one_line(exc) == "none of the 3 COCO images under /d can be read"
    assert _one_line(DataError("plain message")) == "plain message"


def test_ci_runs_the_readme_test_command():
    readme = (REPO / "README.md").read_text()
    ci = (REPO / ".ci" / "run").read_text().strip().splitlines()[-1]
    assert f"```bash\n{ci}\n```" in readme and "pytest" in ci
    assert "```bash\npip install torch==2.13.0 -e . && semavoid +recipe=demo\n```" in readme


@pytest.mark.slow
@pytest.mark.parametrize(
    ("exe", "args", "line", "keys"),
    [
        ("semavoid", ["loss.kl_weigth=1", "trainer.max_steps=1"], "unknown key loss.kl_weigth; valid keys of loss: [",
         ["mass_weight", "preserve_weight", "descriptor_weight"]),
        ("semavoid", ["+recipe=demo", "losss=paper"], "unknown key losss; valid top-level keys: [",
         ["loss", "trainer", "augment", "seed"]),
        ("semavoid", ["loss=papr"], "loss=papr: loss has no option papr; options: [", ["avoid_mass", "paper"]),
        ("semavoid-eval", ["fetures=sift"], "unknown key fetures; valid top-level keys: [", ["features", "matcher"]),
    ],
)  # fmt: skip
def test_a_config_typo_ends_with_the_valid_keys_or_options(tmp_path, exe, args, line, keys):
    res = run_cli([*args, f"hydra.run.dir={tmp_path}/run"], cwd=tmp_path, exe=exe)
    last = res.stderr.strip().splitlines()[-1]
    assert res.returncode == 1 and last.startswith(f"{exe}: error: {line}"), res.stderr
    listed = last.split("[", 1)[1].rstrip("]").split(", ")
    assert set(keys) <= set(listed) and "hydra" not in listed  # the hydra section is Hydra's, not the command's
    assert not (tmp_path / "run" / "checkpoints").exists()


def test_a_features_option_spelled_with_sn_points_to_sn_true():
    from hydra.errors import MissingConfigException

    from semavoid.cli.common import composition_error

    line = composition_error(MissingConfigException("...", "features/demo_teacher+SN", ["demo_teacher", "sift"]))
    assert line.startswith("features=demo_teacher+SN: features has no option demo_teacher+SN; options: [")
    assert line.endswith("the +SN baseline of one method is features=demo_teacher sn=true")


def test_augment_defaults_live_in_one_place_and_its_typos_fail(tmp_path):
    import inspect

    from semavoid.config import AugmentConfig
    from semavoid.data.augment import BatchAugment

    assert "augment" not in OmegaConf.load(REPO / "semavoid" / "conf" / "config.yaml")  # the schema holds them
    signature = {k: p.default for k, p in inspect.signature(BatchAugment).parameters.items()}
    assert signature == vars(AugmentConfig())
    run = parse_train_config(compose_config(["+recipe=demo", "augment.hflip=0.5"], str(tmp_path)))
    assert run.augment == AugmentConfig(hflip=0.5)
    with pytest.raises(ConfigCompositionException, match="augment.hflp"):
        compose_config(["augment.hflp=0.5"], str(tmp_path))
    with pytest.raises(ConfigError, match=r"augment.vflip is a probability in \[0, 1\], got 2.0"):
        parse_train_config(compose_config(["augment.vflip=2"], str(tmp_path)))
