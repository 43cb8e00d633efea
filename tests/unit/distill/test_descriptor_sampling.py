"""The sampled descriptor term (``loss.descriptor_samples``): an unbiased estimate of the dense term from a few
unmasked cells per image, on the device, with gradients on the drawn cells only."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from semavoid.config import parse_train_config
from semavoid.data import synthetic_datamodule
from semavoid.detectors import build_detector
from semavoid.distill import DistillationModule
from semavoid.distill import objective as distill_objective
from semavoid.errors import ConfigError
from semavoid.losses import descriptor_distillation
from tests.conftest import compose_config
from tests.unit.distill.test_module_sync import READS


def maps(d: int = 8, hw: int = 16, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Student, teacher ``(2,d,hw,hw)`` and a mask: image 0 has 200 unmasked cells close to the teacher's (small
    loss), image 1 has 56 unrelated ones (loss about 1), so the pooled mean differs from the mean of per-image means."""
    g = torch.Generator().manual_seed(seed)
    t = torch.randn(2, d, hw, hw, generator=g)
    s = torch.randn(2, d, hw, hw, generator=g)
    s[0] = t[0] + 0.3 * s[0]
    mask = torch.ones(2, hw, hw, dtype=torch.bool)
    mask[0].view(-1)[:200] = False
    mask[1].view(-1)[torch.randperm(hw * hw, generator=g)[:56]] = False
    return s, t, mask


def draws(s, t, mask, kind, n, times, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.stack([descriptor_distillation(s, t, mask, kind, samples=n, generator=g) for _ in range(times)])


@pytest.mark.parametrize("kind", ["cosine", "l2"])
def test_sampled_term_is_an_unbiased_estimate_of_the_dense_term(kind):
    s, t, mask = maps()
    dense = descriptor_distillation(s, t, mask, kind)
    est = draws(s, t, mask, kind, 24, 4000)
    se = est.std() / len(est) ** 0.5
    assert est.std() > 0.02 * dense  # a real estimate: 24 of 200 and of 56 cells scatter
    assert abs(est.mean() - dense) < 4 * se and se < 2e-3 * dense
    # equal weights per image would estimate the mean of the two images' means instead: far off
    per_image = torch.stack(
        [descriptor_distillation(s[i : i + 1], t[i : i + 1], mask[i : i + 1], kind) for i in (0, 1)]
    )
    assert abs(per_image.mean() - dense) > 50 * se


@pytest.mark.parametrize("n", [1, 100, 199, 4096])
def test_sampled_term_never_draws_a_masked_cell(n):
    s, t, mask = maps()
    s = t.clone()
    s[mask[:, None].expand_as(s)] *= -1e6  # opposite on every masked cell: the largest loss there is
    s[0].view(8, -1)[:, 0] *= -1  # one unmasked cell of image 0 (of 200) is opposite too: the term is not 0
    s.requires_grad_(True)
    values = draws(s, t, mask, "cosine", n, 200)
    # 0, or that cell (loss 2) standing for 200 / min(n, 200) cells, over the batch's 256 unmasked cells
    hit = torch.tensor(2 * 200 / min(n, 200) / 256)
    assert (torch.isclose(values, hit, rtol=1e-5) | (values.abs() < 1e-6)).all()
    assert (values > 1e-3).any()
    values.sum().backward()
    assert s.grad[mask[:, None].expand_as(s)].abs().max() == 0


def test_samples_above_the_unmasked_cells_give_the_dense_term_and_its_gradient():
    s, t, mask = maps()
    for kind in ("cosine", "l2"):
        a, b = s.clone().requires_grad_(True), s.clone().requires_grad_(True)
        dense = descriptor_distillation(a, t, mask, kind)
        sampled = descriptor_distillation(b, t, mask, kind, samples=200)  # every unmasked cell of both images
        dense.backward()
        sampled.backward()
        assert torch.allclose(sampled, dense, rtol=1e-6) and torch.allclose(b.grad, a.grad, rtol=1e-5, atol=1e-9)
        beyond = descriptor_distillation(s, t, mask, kind, samples=10_000)  # more than the map's 256 cells
        assert torch.allclose(beyond, dense, rtol=1e-6)


def test_gradient_reaches_the_drawn_unmasked_cells_only():
    s, t, mask = maps()
    s.requires_grad_(True)
    descriptor_distillation(s, t, mask, "cosine", samples=30).backward()
    touched = s.grad.abs().sum(dim=1) > 0  # (2, h, w)
    assert touched.flatten(1).sum(dim=1).tolist() == [30, 30]
    assert not (touched & mask).any()


def test_no_unmasked_cell_gives_a_zero_attached_to_the_student():
    s, t, _ = maps()
    s.requires_grad_(True)
    everything = torch.ones(2, 32, 32, dtype=torch.bool)
    zero = descriptor_distillation(s, t, everything, "l2", stride=2, samples=16)
    zero.backward()
    assert zero.item() == 0 and zero.requires_grad and torch.equal(s.grad, torch.zeros_like(s))


def test_dense_term_is_unchanged_by_the_option():
    s, t, mask = maps()
    for kind in ("cosine", "l2"):
        a, b = F.normalize(s, dim=1), F.normalize(t, dim=1)
        per_cell = 1 - (a * b).sum(dim=1) if kind == "cosine" else (a - b).square().sum(dim=1)
        reference = torch.where(~mask, per_cell, torch.zeros_like(per_cell)).sum() / (~mask).sum()
        for samples in (None, 0):
            assert torch.equal(descriptor_distillation(s, t, mask, kind, samples=samples), reference)
    for bad in (-1, 2.0, True):
        with pytest.raises(ValueError, match="samples"):
            descriptor_distillation(s, t, mask, samples=bad)


def test_sampled_term_reads_nothing_on_the_host(monkeypatch):
    s, t, mask = maps()
    s.requires_grad_(True)
    reads = watch_reads(monkeypatch)
    loss = descriptor_distillation(s, t, mask, "cosine", stride=1, samples=16)
    loss.backward()
    monkeypatch.undo()
    assert reads == [] and torch.isfinite(loss)


@pytest.fixture
def data64():
    return synthetic_datamodule(avoid=["person"], size=64, num_train=4, num_val=2, num_test=2, batch_size=2)


def watch_reads(monkeypatch) -> list[str]:
    """Every host read of a tensor (``bool``, ``.item()``, ...; test_module_sync's list) from now on."""
    reads = []
    for name in READS:
        original = getattr(torch.Tensor, name)

        def read(self, *a, _original=original, _name=name, **k):
            reads.append(_name)
            return _original(self, *a, **k)

        monkeypatch.setattr(torch.Tensor, name, read)
    return reads


@pytest.mark.filterwarnings("ignore:You are trying to `self.log")  # no Trainer: the step alone
@pytest.mark.parametrize(("name", "samples"), [("xfeat", 4), ("xfeat", None), ("aliked", 50)])
def test_module_draws_descriptor_samples_unmasked_cells_without_a_host_read(data64, monkeypatch, name, samples):
    spec = {"name": name, **({"model_name": "aliked-t16"} if name == "aliked" else {})}
    torch.manual_seed(0)
    loss = {"descriptor_weight": 1.0, "descriptor_samples": samples}
    m = DistillationModule(build_detector(spec), build_detector(spec), loss=loss)
    data64.setup("fit")
    batch = next(iter(data64.train_dataloader()))
    grads = []

    def recorded(student_desc, *args, **kwargs):
        watched = student_desc.view_as(student_desc)  # its gradient is the term's alone (heads read the map too)
        watched.register_hook(grads.append)
        return descriptor_distillation(watched, *args, **kwargs)

    monkeypatch.setattr(distill_objective, "descriptor_distillation", recorded)
    with pytest.MonkeyPatch.context() as mp:
        reads = watch_reads(mp)
        step = m.training_step(batch, 0)
    assert reads == []
    step.backward()
    touched = grads[0].abs().sum(dim=1) > 0  # (B, h, w)
    stride = 64 // touched.shape[-1]
    keep = ~F.max_pool2d(batch["mask"].float()[:, None], stride)[:, 0].bool()
    assert not (touched & ~keep).any()
    expected = keep.flatten(1).sum(dim=1).clamp_max(samples or keep[0].numel())
    assert touched.flatten(1).sum(dim=1).tolist() == expected.tolist() and expected.min() > 0


def test_descriptor_samples_config(tmp_path):
    tiny = {"name": "tiny_cnn", "width": 4}
    for bad in (-1,):
        with pytest.raises(ConfigError, match="loss.descriptor_samples must be null or an integer >= 0"):
            DistillationModule(build_detector(tiny), build_detector(tiny), loss={"descriptor_samples": bad})
    with pytest.raises(ConfigError, match="descriptor_samples"):
        DistillationModule(build_detector(tiny), build_detector(tiny), loss={"descriptor_samples": 1.5})
    for name in ("disk", "aliked", "xfeat"):
        cfg = compose_config([f"+recipe=misanthrope_{name}"], str(tmp_path))
        assert cfg.loss.descriptor_samples == 1024
        cfg = compose_config([f"+recipe=misanthrope_{name}", "loss.descriptor_samples=null"], str(tmp_path))
        parse_train_config(cfg)
        assert cfg.loss.descriptor_samples is None
    with pytest.raises(ConfigError, match="descriptor_samples"):
        parse_train_config(compose_config(["loss.descriptor_samples=-2"], str(tmp_path)))


def test_aliked_dense_map_is_kornias_feature_map_before_its_normalisation():
    det = build_detector({"name": "aliked", "model_name": "aliked-t16"}).eval()
    x = torch.rand(2, 3, 40, 56, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        feature_map, _ = det.net.extract_dense_map(x)
        _, dense = det.dense(x)
    assert dense.shape == feature_map.shape and not torch.allclose(dense.norm(dim=1), torch.ones(2, 40, 56))
    assert torch.equal(F.normalize(dense, dim=1), feature_map)
