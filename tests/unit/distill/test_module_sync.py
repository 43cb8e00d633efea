"""The training step leaves its bookkeeping on the device: on a GPU every read of a device value on the host
(``bool``, ``int``, ``.item()``, ...) stalls the host until the queued kernels are done."""

from __future__ import annotations

import sys

import pytest
import torch

from semavoid.detectors import build_detector
from semavoid.distill import DistillationModule
from tests.conftest import REPO, cpu_trainer
from tests.unit.distill.test_module import NaNFirstImage

READS = ("__bool__", "__int__", "__float__", "__index__", "item", "tolist", "cpu", "numpy")
MODULE = str(REPO / "semavoid" / "distill")  # the module and its DeferredFlag


class Watched(DistillationModule):
    """Records, per hook, where a tensor was read on the host while ``training_step``/``optimizer_step`` ran."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.hooks: list[str] = []
        self.reads: list[tuple[str, str, str]] = []  # (hook, method, file:line)

    def _watch(self, hook, fn, *args, **kwargs):
        self.hooks.append(hook)
        try:
            return fn(*args, **kwargs)
        finally:
            self.hooks.pop()

    def training_step(self, *args):
        return self._watch("training_step", super().training_step, *args)

    def optimizer_step(self, *args, **kwargs):
        return self._watch("optimizer_step", super().optimizer_step, *args, **kwargs)


@pytest.fixture
def watched(monkeypatch):
    def build(teacher=None, **kwargs):
        spec = {"name": "tiny_cnn", "width": 4}
        module = Watched(teacher or build_detector(spec), build_detector(spec), student_init="scratch", **kwargs)
        for name in READS:
            original = getattr(torch.Tensor, name)

            def read(self, *a, _original=original, _name=name, **k):
                if module.hooks:
                    caller = sys._getframe(1)
                    module.reads.append((module.hooks[-1], _name, f"{caller.f_code.co_filename}:{caller.f_lineno}"))
                return _original(self, *a, **k)

            monkeypatch.setattr(torch.Tensor, name, read)
        return module

    return build


EXTRA_TERMS = {"mass_weight": 1.0, "mass_form": "log", "preserve_weight": 1.0, "preserve_keypoints": 8,
               "peak_weight": 1.0, "peak_keypoints": 4}  # fmt: skip


@pytest.mark.parametrize(
    "teacher,terms", [(None, {}), (NaNFirstImage(), {}), (None, EXTRA_TERMS)], ids=["finite", "nan-teacher", "extras"]
)
def test_training_step_reads_nothing_on_the_host_and_optimizer_step_once(
    tmp_path, tiny_datamodule, watched, teacher, terms
):
    module = watched(teacher, loss={"max_skips_in_a_row": 10, **terms})
    cpu_trainer(tmp_path, max_steps=3, limit_val_batches=0).fit(module, datamodule=tiny_datamodule)
    in_step = [r for r in module.reads if r[0] == "training_step"]
    assert in_step == []
    # the skip decision, once per optimizer step (the optimizer's own CPU step counters are not the module's)
    own = [r for r in module.reads if r[0] == "optimizer_step" and r[2].startswith(MODULE)]
    assert len(own) == 3, own
    assert module.skipped_steps == (3 if teacher is not None else 0)
