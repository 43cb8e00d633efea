"""Shared fixtures: tiny synthetic data, tiny detectors, config composition."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_module

from semavoid.data import synthetic_datamodule

os.environ.setdefault("OMP_NUM_THREADS", "2")
torch.set_num_threads(2)

# Every test reaches the repository through these, wherever its folder sits under tests/.
TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent
SHARED = REPO.parent / "shared"  # data shared with the checkout, not versioned in it (photos, the paper's sources)

# The optional back-ends (ultralytics, torchreid and the torchvision they import) are installed apart, in .extras/
# (README's test command), and put on sys.path only by the tests that use them: a torchvision whose compiled ops
# do not load kills `import lightning` in every process that imports it before semavoid (DDP's spawned workers do).
EXTRAS = REPO / ".extras"


def has_extra(module: str) -> bool:
    """Whether ``module`` is importable, from the environment or from ``.extras/``."""
    return importlib.util.find_spec(module) is not None or (EXTRAS / module).is_dir()


@pytest.fixture
def extras():
    """``.extras/`` on sys.path for one test (torchvision guarded first); the env for subprocesses that need it."""
    from semavoid._torchvision import guard_import

    added = EXTRAS.is_dir() and str(EXTRAS) not in sys.path
    if added:
        sys.path.insert(0, str(EXTRAS))
        importlib.invalidate_caches()
    guard_import()
    yield {"PYTHONPATH": os.pathsep.join(p for p in (str(EXTRAS), os.environ.get("PYTHONPATH")) if p)}
    if added:
        sys.path.remove(str(EXTRAS))


@pytest.fixture
def tiny_datamodule():
    """32x32 scenes, a handful of images per split."""
    return synthetic_datamodule(
        avoid=["person"],
        size=32,
        num_train=16,
        num_val=4,
        num_test=4,
        batch_size=4,
        clutter=3,
        objects=(1, 2),
        scale=(0.4, 0.6),
    )


def cpu_trainer(tmp_path, **kw):
    """A quiet CPU Lightning Trainer for tests (4 steps, a 1-batch validation every 2 steps); ``kw`` overrides."""
    import lightning as L

    args = dict(
        max_steps=4,
        val_check_interval=2,
        limit_val_batches=1,
        check_val_every_n_epoch=None,
        accelerator="cpu",
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        num_sanity_val_steps=0,
        default_root_dir=str(tmp_path),
    )
    args.update(kw)
    return L.Trainer(**args)


def compose_config(overrides: list[str], output_dir: str):
    """The training config exactly as the CLI composes it (package config module), with a fixed output dir."""
    with initialize_config_module("semavoid.conf", version_base="1.3"):
        return compose("config", overrides=[*overrides, f"paths.output_dir={output_dir}"])


TINY_TRAIN = [
    "trainer.max_steps=4",
    "trainer.val_check_interval=2",
    "trainer.limit_val_batches=1",
    "trainer.enable_progress_bar=false",
    "trainer.accelerator=cpu",
    "trainer.precision=32",
    "data.size=32",
    "data.num_train=16",
    "data.num_val=4",
    "data.num_test=4",
    "data.batch_size=4",
    "data.clutter=3",
    "metrics.ks=[4,8]",
    "metrics.k=8",
]


def compose_eval(overrides: list[str], output_dir: str):
    """The ``semavoid-eval`` config as the CLI composes it, with a fixed output dir."""
    with initialize_config_module("semavoid.conf", version_base="1.3"):
        return compose("eval", overrides=[*overrides, f"paths.output_dir={output_dir}"])


def compose_command(config_name: str, overrides: list[str]):
    """The config of a single-purpose command (``export``, ``paper_table``, ``footage``) as its CLI composes it
    (the command's module must be imported: it stores the schema the config is composed on)."""
    with initialize_config_module("semavoid.conf", version_base="1.3"):
        return compose(config_name, overrides=overrides)


def run_cli(args: list[str], cwd, timeout: int = 600, exe: str = "semavoid", env_extra: dict | None = None):
    """Run an installed console script (``exe``) in ``cwd``; the completed process, its output captured as text."""
    env = {**os.environ, "HYDRA_FULL_ERROR": "0", "OMP_NUM_THREADS": "2", **(env_extra or {})}
    return subprocess.run([exe, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
