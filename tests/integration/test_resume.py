"""kill -9 a training, resume from its last checkpoint: the per-step losses continue as if nothing happened."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import time

import pytest

from tests.conftest import TINY_TRAIN

STEPS = 40
ARGS = ["+recipe=demo", *TINY_TRAIN, f"trainer.max_steps={STEPS}", "trainer.log_every_n_steps=1", "data.num_train=64"]


def losses(run_dir) -> dict[int, float]:
    """train/loss by global step (1-based) from the run's CSV log."""
    with open(run_dir / "csv" / "metrics.csv") as f:
        return {int(r["step"]) + 1: float(r["train/loss"]) for r in csv.DictReader(f) if r.get("train/loss")}


def cli(*args, cwd):
    env = {**os.environ, "OMP_NUM_THREADS": "2"}
    return subprocess.Popen(
        ["semavoid", *args], cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )


@pytest.mark.slow
def test_kill_minus_9_then_resume_gives_the_uninterrupted_loss_sequence(tmp_path):
    ref = tmp_path / "uninterrupted"
    assert cli(*ARGS, f"hydra.run.dir={ref}", cwd=tmp_path).wait(timeout=600) == 0
    expected = losses(ref)
    assert len(expected) == STEPS

    crashed = tmp_path / "crashed"
    proc = cli(*ARGS, f"hydra.run.dir={crashed}", cwd=tmp_path)
    last = crashed / "checkpoints" / "last.ckpt"
    deadline = time.time() + 300
    saves, seen = 0, None
    while saves < 3 and time.time() < deadline and proc.poll() is None:  # kill after the third checkpoint save
        if last.exists() and last.stat().st_mtime_ns != seen:
            seen, saves = last.stat().st_mtime_ns, saves + 1
        time.sleep(0.01)
    if proc.poll() is not None:
        pytest.skip("the training finished before it could be killed (machine too fast for this test)")
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()

    resumed = tmp_path / "resumed"
    res = cli(*ARGS, f"ckpt_path={last}", f"hydra.run.dir={resumed}", cwd=tmp_path)
    assert res.wait(timeout=600) == 0, res.stderr.read()[-3000:]
    after = losses(resumed)
    assert after and min(after) > 1 and max(after) == STEPS  # the global step continued from the checkpoint
    for step, loss in after.items():
        assert loss == pytest.approx(expected[step], rel=1e-5, abs=1e-7), step
