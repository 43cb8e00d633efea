"""The paper's attack protocol (``benchmark.attack: fixed``): one attacker, trained once on the features of a fixed
method (``attacker_features``, DeDoDe in the paper) of the attack images, applied to every compared method's
features. ``attack: adaptive`` trains an attacker per method on that method's own features instead."""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

from omegaconf import OmegaConf

from ..errors import ConfigError
from ..eval.cache import FeatureCache
from ..features import PlainExtractor, build_features
from .inversion import AttackSample, InversionModule, SparseFeatureDataset

if TYPE_CHECKING:
    from .benchmark import PrivacyConfig

log = logging.getLogger("semavoid.eval")

__all__ = ["ATTACKS", "ATTACKER_BUDGETS", "attacker_extractor", "fixed_attack", "fixed_budgets"]

ATTACKS = ("adaptive", "fixed")
# each: one fixed attacker per budget; all: one for every budget (InvSfM trains one network over point densities)
ATTACKER_BUDGETS = ("each", "all")

# one fixed attack per key in this process: the compared methods of one run share it (and its checkpoint lives in
# the folder of the first method, where a rerun finds it)
_TRAINED: dict[str, tuple[InversionModule, float, int]] = {}


def attacker_extractor(conf: PrivacyConfig) -> PlainExtractor:
    """The fixed attacker's feature method: ``conf/features/<attacker_features>.yaml`` (or a ``.yaml`` path) merged
    with ``attacker_overrides``; its ``${benchmark.max_keypoints}`` resolves to ``conf.max_keypoints``."""
    name = conf.attacker_features
    path = Path(name)
    if not (path.suffix in (".yaml", ".yml") and path.is_file()):
        res = resources.files("semavoid.conf").joinpath("features", f"{name}.yaml")
        if not res.is_file():
            raise ConfigError(f"benchmark.attacker_features={name!r} is neither conf/features/<name> nor a .yaml file")
        path = Path(str(res))
    root = OmegaConf.create({"benchmark": {"max_keypoints": conf.max_keypoints}})
    root.features = OmegaConf.merge(OmegaConf.load(path), conf.attacker_overrides or {})
    spec = OmegaConf.to_container(root, resolve=True)["features"]
    return PlainExtractor(build_features(spec))


def fixed_budgets(conf: PrivacyConfig, budget_name: str, fraction: float) -> tuple[str, list[float]]:
    """The fixed attacker that serves ``budget_name``: its name (checkpoint ``attack/fixed-<name>.ckpt``) and the
    budget fractions it trains on: this budget's (``attacker_budgets: each``) or every budget's (``all``: ``all``,
    the same attacker for each budget)."""
    if conf.attacker_budgets == "all":
        return "all", sorted(conf.budgets.values())
    return budget_name, [fraction]


def fixed_attack(
    conf: PrivacyConfig,
    out_dir: Path,
    budget_name: str,
    samples: Callable[[FeatureCache], list[AttackSample]],
    train: Callable[..., InversionModule],
    key_of: Callable[[float, str], str],
) -> tuple[InversionModule, float, int]:
    """The fixed attacker of one budget: ``(model, descriptor scale, input channels)``.

    Trained on ``samples(cache)`` (the attack images' budget features from the attacker's method, cached in
    ``out_dir/attacker_features.h5``) with ``train(dataset, ckpt, key)``, once per process and key; ``key_of(scale,
    identity)`` is the attack's identity (:func:`~semavoid.privacy.attack.attack_key`).
    """
    extractor = attacker_extractor(conf)
    with FeatureCache(out_dir / "attacker_features.h5", extractor) as cache:
        memo = json.dumps({"key": key_of(0.0, cache.identity), "attack_images": conf.attack_images})
        if memo in _TRAINED:
            log.info("privacy %s: reusing the fixed attack (%s features)", budget_name, extractor_label(conf))
            return _TRAINED[memo]
        train_s = samples(cache)
        identity = cache.identity
    scale = SparseFeatureDataset.scale_for(train_s)
    data = SparseFeatureDataset(train_s, scale, conf.with_score)
    log.info("privacy %s: training the fixed attack on %d samples of %s features", budget_name, len(train_s),
             extractor_label(conf))  # fmt: skip
    model = train(data, out_dir / "attack" / f"fixed-{budget_name}.ckpt", key_of(scale, identity))
    _TRAINED[memo] = (model, scale, int(data[0]["features"].shape[0]))
    return _TRAINED[memo]


def extractor_label(conf: PrivacyConfig) -> str:
    """The attacker's feature method as the logs and the results name it."""
    return Path(conf.attacker_features).stem


def check_channels(expected: int, got: int, method: str, conf: PrivacyConfig) -> None:
    """The audited features must have the fixed attacker's input channels (descriptor dim + 1 [+ 1])."""
    if expected != got:
        raise ConfigError(
            f"attack=fixed: the attacker reads {extractor_label(conf)} features ({expected - 1 - conf.with_score}-dim "
            f"descriptors) but {method} has {got - 1 - conf.with_score}-dim ones: give every compared method the "
            "attacker's descriptor (compare_overrides={descriptor: ...}), or benchmark.attack=adaptive"
        )


def reset() -> None:
    """Forget the fixed attacks trained in this process (their checkpoints stay on disk)."""
    _TRAINED.clear()


def describe(conf: PrivacyConfig) -> dict[str, Any]:
    """What ``results.json``'s info records of the protocol."""
    out: dict[str, Any] = {"attack": conf.attack}
    if conf.attack == "fixed":
        out["attacker_features"] = extractor_label(conf)
        out["attacker_budgets"] = conf.attacker_budgets
    out["attack_training"] = {"steps": conf.steps, "batch_size": conf.batch_size, "lr": conf.lr, "size": conf.size}
    return out


def protocol(conf: PrivacyConfig) -> str:
    """One sentence on the attack protocol and its training, for the report's header."""
    if conf.attack == "fixed":
        scope = "one attacker for every budget" if conf.attacker_budgets == "all" else "one attacker per budget"
        who = f"fixed, {scope}, trained on {extractor_label(conf)} features and applied to every method"
    else:
        who = "adaptive, one attacker per budget trained on this method's own features"
    net = f"U-Net width {conf.base_channels}, depth {conf.depth}" + (", refined" if conf.refine else "")
    loss = f"L1 + {conf.perceptual_weight:g} x perceptual" if conf.perceptual_weight > 0 else "L1"
    return (
        f"Attack: {who}. Training: {conf.steps} steps, batch {conf.batch_size}, Adam with learning rate "
        f"{conf.lr:g}, {conf.size} x {conf.size} attack images; {net}; {loss} loss."
    )
