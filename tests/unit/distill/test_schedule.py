import pytest
import torch

from semavoid.distill.schedule import WarmupPlateau


def make(warmup=500, patience=30, lr=5e-4):
    opt = torch.optim.AdamW([torch.nn.Parameter(torch.zeros(1))], lr=lr, weight_decay=1e-4)
    return opt, WarmupPlateau(opt, warmup_steps=warmup, start_lr=1e-9, factor=0.5, patience=patience)


def lr_of(opt):
    return opt.param_groups[0]["lr"]


def test_linear_warmup_from_start_lr_to_peak():
    opt, sched = make()
    trace = []
    for _ in range(600):
        trace.append(lr_of(opt))
        opt.step()
        sched.step()
    assert trace[0] == pytest.approx(1e-9)
    assert trace[250] == pytest.approx(1e-9 + (5e-4 - 1e-9) / 2)
    assert trace[499] < 5e-4 and trace[500] == pytest.approx(5e-4) and trace[599] == pytest.approx(5e-4)
    assert all(b >= a for a, b in zip(trace, trace[1:]))


def test_halves_at_exactly_the_patience_th_stale_validation():
    opt, sched = make(warmup=0, patience=30)
    assert not sched.report(1.0)  # first value is an improvement over +inf
    for _ in range(29):
        assert not sched.report(1.0)
    assert lr_of(opt) == pytest.approx(5e-4)
    assert sched.report(1.0)  # the 30th stale validation
    assert lr_of(opt) == pytest.approx(2.5e-4)
    opt.step()
    sched.step()
    assert lr_of(opt) == pytest.approx(2.5e-4)  # the step-wise warm-up keeps the halved scale
    for _ in range(29):
        sched.report(2.0)
    assert lr_of(opt) == pytest.approx(2.5e-4)
    sched.report(2.0)
    assert lr_of(opt) == pytest.approx(1.25e-4) and sched.reductions == [31, 61]


def test_improvement_resets_the_stale_count_and_nan_is_stale():
    opt, sched = make(warmup=0, patience=3)
    sched.report(1.0)
    sched.report(1.0)
    sched.report(1.0)
    sched.report(0.5)  # improvement
    sched.report(float("nan"))
    sched.report(0.5)
    assert lr_of(opt) == pytest.approx(5e-4)
    sched.report(0.5)
    assert lr_of(opt) == pytest.approx(2.5e-4)


def test_state_dict_round_trip_keeps_plateau_state():
    opt, sched = make(warmup=10, patience=2)
    for _ in range(5):
        opt.step()
        sched.step()
    sched.report(1.0)
    sched.report(1.0)
    sched.report(1.0)
    state = sched.state_dict()
    opt2, sched2 = make(warmup=10, patience=2)
    sched2.load_state_dict(state)
    assert (sched2.scale, sched2.best, sched2.num_stale, sched2.last_epoch) == (0.5, 1.0, 0, 5)


def test_invalid_arguments():
    opt = torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=1.0)
    with pytest.raises(ValueError):
        WarmupPlateau(opt, factor=1.5)
    with pytest.raises(ValueError):
        WarmupPlateau(opt, patience=0)


def test_cosine_decay_reaches_zero_at_decay_steps_and_composes_with_halving():
    p = torch.nn.Parameter(torch.zeros(1))
    opt = torch.optim.SGD([p], lr=1.0)
    sched = WarmupPlateau(opt, warmup_steps=10, start_lr=0.0, patience=1, decay_steps=30)
    lrs = []
    for _ in range(35):
        lrs.append(lr_of(opt))
        opt.step()
        sched.step()
    assert lrs[10] == pytest.approx(1.0) and lrs[20] == pytest.approx(0.5)  # half-way down the half cosine
    assert all(a >= b for a, b in zip(lrs[10:], lrs[11:])) and lrs[30:] == [0.0] * 5
    sched.report(1.0)
    sched.report(2.0)  # stale: the plateau halving multiplies the decayed lr
    assert sched.scale == 0.5 and lr_of(opt) == 0.0
    with pytest.raises(ValueError, match="decay_steps"):
        WarmupPlateau(torch.optim.SGD([p], lr=1.0), warmup_steps=10, decay_steps=10)


def test_decay_steps_is_validated_and_reaches_the_scheduler(tmp_path):
    from semavoid.config import parse_train_config
    from semavoid.errors import ConfigError
    from tests.conftest import compose_config

    cfg = compose_config(["+recipe=demo", "optim.decay_steps=20"], str(tmp_path))
    with pytest.raises(ConfigError, match="decay_steps"):
        parse_train_config(cfg)
    cfg = compose_config(["+recipe=demo", "optim.decay_steps=600"], str(tmp_path))
    parse_train_config(cfg)
    from semavoid.detectors import build_detector
    from semavoid.distill.module import DistillationModule

    tiny = {"name": "tiny_cnn", "width": 4}
    module = DistillationModule(build_detector(tiny), build_detector(tiny), optim=cfg.optim)
    assert module.configure_optimizers()["lr_scheduler"]["scheduler"].decay_steps == 600
