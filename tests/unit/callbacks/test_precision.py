"""kornia's DeDoDe autocast follows the trainer's precision (it runs its own float16 autocast on CUDA otherwise)."""

from __future__ import annotations

import contextlib
import warnings

import lightning as L
import pytest
import torch
from hydra.utils import instantiate
from torch import nn

from semavoid.callbacks import DetectorPrecision, autocast_dtype_for
from semavoid.detectors import DeDoDeL, TinyCNN
from semavoid.errors import ConfigError
from tests.conftest import compose_config

REAL_AUTOCAST = torch.autocast


class FakeCuda(torch.Tensor):
    """A CPU tensor that says it is on CUDA, so kornia's ``enabled=... and x.is_cuda`` takes its CUDA branch."""

    @property
    def is_cuda(self) -> bool:  # ops on a subclass return the subclass: every layer's input says so too
        return True


def cpu_for_cuda(device_type: str, dtype: torch.dtype | None = None, enabled: bool = True, cache_enabled=None):
    """``torch.autocast`` with "cuda" run as CPU autocast: same override rules (an inner context replaces the outer)."""
    return REAL_AUTOCAST("cpu" if device_type == "cuda" else device_type, dtype=dtype, enabled=enabled)


def conv_dtypes(detector: nn.Module, images: torch.Tensor, outer: torch.dtype | None) -> set[torch.dtype]:
    """The dtypes every Conv2d of ``detector`` computes in (its outputs), under an outer autocast like Lightning's."""
    seen: set[torch.dtype] = set()
    hooks = [
        m.register_forward_hook(lambda m, i, o: seen.add(o.dtype)) for m in detector.modules() if type(m) is nn.Conv2d
    ]
    outer_ctx = REAL_AUTOCAST("cpu", dtype=outer) if outer is not None else contextlib.nullcontext()
    try:
        with outer_ctx, torch.no_grad():
            out = detector(images.as_subclass(FakeCuda))
    finally:
        for h in hooks:
            h.remove()
    assert out.dtype == torch.float32 and len(hooks) > 40  # 16 VGG convs + 4 refiners x (8 blocks x 2 + 2)
    return seen


class Holder(nn.Module):
    """Stands in for the distillation module: a teacher and a student somewhere among its submodules."""

    def __init__(self, teacher: nn.Module, student: nn.Module):
        super().__init__()
        self.teacher, self.student = teacher, student


class FakeTrainer:
    def __init__(self, precision: str):
        self.precision = precision


@pytest.fixture(scope="module")
def dedode():
    torch.manual_seed(0)
    return DeDoDeL().eval()  # random weights: the dtypes do not depend on them


@pytest.mark.parametrize(
    "precision, outer, expected",
    [
        ("32-true", None, torch.float32),
        ("bf16-mixed", torch.bfloat16, torch.bfloat16),  # today: kornia's float16 inside bfloat16, a dtype-mix error
        pytest.param("16-mixed", torch.float16, torch.float16, marks=pytest.mark.slow),  # kornia's default already
    ],
)
def test_dedode_layers_run_in_the_trainers_precision_on_cuda(dedode, monkeypatch, precision, outer, expected):
    monkeypatch.setattr(torch, "autocast", cpu_for_cuda)  # kornia calls torch.autocast("cuda", ...)
    images = torch.rand(1, 3, 16, 16)
    if outer is None:  # the emulation takes kornia's CUDA branch: its default autocast is float16
        assert conv_dtypes(dedode, images, None) == {torch.float16}
    callback, holder = DetectorPrecision(), Holder(dedode, nn.Sequential(dedode))
    callback.setup(FakeTrainer(precision), holder, "fit")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # e.g. torch's "target dtype is not supported" for a float32 autocast
            assert conv_dtypes(dedode, images, outer) == {expected}
    finally:
        callback.teardown(FakeTrainer(precision), holder, "fit")
    assert dedode.autocast_dtype == torch.float16  # its own amp_dtype again, for inference after training


def test_amp_dtype_option_and_set_autocast(dedode):
    kornia_modules = [m for m in dedode.net.modules() if hasattr(m, "amp_dtype")]
    assert len(kornia_modules) == 5  # the VGG19 encoder and the 4 refiners each open their own autocast
    assert dedode.set_autocast(None) == torch.float16 and not any(m.amp for m in kornia_modules)
    assert dedode.set_autocast(torch.bfloat16) is None
    assert all(m.amp and m.amp_dtype == torch.bfloat16 for m in kornia_modules)
    assert dedode.set_autocast(torch.float32) == torch.bfloat16 and dedode.autocast_dtype is None  # float32: none
    with pytest.raises(ValueError, match="autocast dtype"):
        dedode.set_autocast(torch.float64)
    assert dedode.set_autocast(torch.float16) is None and dedode.autocast_dtype == torch.float16
    assert DeDoDeL(amp_dtype="float32").autocast_dtype is None
    with pytest.raises(ValueError, match="amp_dtype"):
        DeDoDeL(amp_dtype="half")
    assert TinyCNN(width=4).set_autocast(torch.float16) is None  # no autocast of its own: nothing to set


def test_precision_names_map_to_autocast_dtypes():
    assert autocast_dtype_for("32-true") is None and autocast_dtype_for(32) is None
    assert autocast_dtype_for("16-mixed") == torch.float16 and autocast_dtype_for("bf16-mixed") == torch.bfloat16
    assert autocast_dtype_for("bf16-true") is None and autocast_dtype_for("64-true") is None
    with pytest.raises(ConfigError, match="transformer-engine.*16-mixed"):
        autocast_dtype_for("transformer-engine")


class Recorder(L.LightningModule):
    """Holds a DeDoDe-L and records the autocast its layers are set to during training (without running it)."""

    def __init__(self, detector: DeDoDeL):
        super().__init__()
        self.detector, self.w = detector, nn.Parameter(torch.zeros(()))
        self.seen: list[torch.dtype | None] = []

    def training_step(self, batch, batch_idx):
        self.seen.append(self.detector.autocast_dtype)
        return (self.w - batch[0]).square().mean()

    def configure_optimizers(self):
        return torch.optim.SGD([self.w], lr=0.1)

    def train_dataloader(self):
        return torch.utils.data.DataLoader(torch.utils.data.TensorDataset(torch.rand(2)), batch_size=1)


@pytest.mark.parametrize("precision, expected", [("32", None), ("bf16-mixed", torch.bfloat16)])
def test_the_default_callbacks_set_it_in_a_real_trainer(dedode, tmp_path, precision, expected):
    cfg = compose_config([], str(tmp_path))
    callbacks = [instantiate(c) for c in cfg.callbacks.values() if c is not None]
    (callback,) = [c for c in callbacks if isinstance(c, DetectorPrecision)]
    module = Recorder(dedode)
    trainer = L.Trainer(
        accelerator="cpu",
        precision=precision,
        max_steps=1,
        callbacks=[callback],
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        default_root_dir=tmp_path,
    )
    trainer.fit(module)
    assert module.seen == [expected] and module.detector.autocast_dtype == torch.float16  # restored after fit
