"""Shared fixtures: tiny synthetic data, tiny detectors, config composition."""

from __future__ import annotations

import os

import pytest
import torch
from hydra import compose, initialize_config_module

from semavoid.data import synthetic_datamodule

os.environ.setdefault("OMP_NUM_THREADS", "2")
torch.set_num_threads(2)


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
