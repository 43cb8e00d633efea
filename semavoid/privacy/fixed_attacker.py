"""The fixed attacker of the paper's protocol (``benchmark.attack: fixed``): one attacker, trained once on the
features of a fixed method (``attacker_features``, DeDoDe in the paper) of the attack images, applied to every
compared method's features. ``attack: adaptive`` trains an attacker per method on that method's own features
instead (:mod:`semavoid.privacy.benchmark`)."""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

from ..errors import ConfigError
from ..eval.core.cache import FeatureCache
from ..features import PlainExtractor, build_features
from .config import AttackerConfig
from .inversion import AttackSample, InversionModule, SparseFeatureDataset

log = logging.getLogger("semavoid.eval")

__all__ = ["features_spec", "attacker_extractor", "check_channels", "fixed_attack", "fixed_budgets", "reset"]

# one fixed attack per key in this process: the compared methods of one run share it (and its checkpoint lives in
# the folder of the first method, where a rerun finds it)
_TRAINED: dict[str, tuple[InversionModule, float, int]] = {}


def features_spec(name: str, overrides: Mapping[str, Any] | None, max_keypoints: int) -> dict[str, Any]:
    """A feature method's config: ``conf/features/<name>.yaml`` (or a ``.yaml`` path) merged with ``overrides``;
    its ``${benchmark.max_keypoints}`` resolves to ``max_keypoints``.

    Raises:
        ConfigError: ``name`` is neither.
    """
    path = Path(name)
    if not (path.suffix in (".yaml", ".yml") and path.is_file()):
        res = resources.files("semavoid.conf").joinpath("features", f"{name}.yaml")
        if not res.is_file():
            raise ConfigError(f"attacker_features={name!r} is neither conf/features/<name> nor a .yaml file")
        path = Path(str(res))
    root = OmegaConf.create({"benchmark": {"max_keypoints": max_keypoints}})
    root.features = OmegaConf.merge(OmegaConf.load(path), overrides or {})
    return OmegaConf.to_container(root, resolve=True)["features"]


def attacker_extractor(conf: AttackerConfig, max_keypoints: int) -> PlainExtractor:
    """The fixed attacker's feature method: :func:`features_spec` of ``attacker_features`` and
    ``attacker_overrides``."""
    return PlainExtractor(build_features(features_spec(conf.attacker_features, conf.attacker_overrides, max_keypoints)))


def fixed_budgets(conf: AttackerConfig, budgets: Mapping[str, float], budget_name: str) -> tuple[str, list[float]]:
    """The fixed attacker that serves ``budget_name`` (a key of ``budgets``, name -> fraction of the pixels): its
    name (checkpoint ``attack/fixed-<name>.ckpt``) and the budget fractions it trains on: this budget's
    (``attacker_budgets: each``) or every budget's (``all``: ``all``, the same attacker for each budget)."""
    if conf.attacker_budgets == "all":
        return "all", sorted(budgets.values())
    return budget_name, [budgets[budget_name]]


def fixed_attack(
    conf: AttackerConfig,
    max_keypoints: int,
    out_dir: Path,
    budget_name: str,
    samples: Callable[[FeatureCache], list[AttackSample]],
    train: Callable[..., InversionModule],
    key_of: Callable[[float, str], str],
) -> tuple[InversionModule, float, int]:
    """The fixed attacker of one budget: ``(model, descriptor scale, input channels)``.

    Trained on ``samples(cache)`` (the attack images' budget features from the attacker's method, at most
    ``max_keypoints`` per image, cached in ``out_dir/attacker_features.h5``) with ``train(dataset, ckpt, key)``, once
    per process and key; ``key_of(scale, identity)`` is the attack's identity, every setting that shapes it
    (:func:`~semavoid.privacy.attack.attack_key`).
    """
    extractor = attacker_extractor(conf, max_keypoints)
    with FeatureCache(out_dir / "attacker_features.h5", extractor) as cache:
        memo = key_of(0.0, cache.identity)
        if memo in _TRAINED:
            log.info("privacy %s: reusing the fixed attack (%s features)", budget_name, conf.attacker_label)
            return _TRAINED[memo]
        train_s = samples(cache)
        identity = cache.identity
    scale = SparseFeatureDataset.scale_for(train_s)
    data = SparseFeatureDataset(train_s, scale, conf.with_score)
    log.info("privacy %s: training the fixed attack on %d samples of %s features", budget_name, len(train_s),
             conf.attacker_label)  # fmt: skip
    model = train(data, out_dir / "attack" / f"fixed-{budget_name}.ckpt", key_of(scale, identity))
    _TRAINED[memo] = (model, scale, int(data[0]["features"].shape[0]))
    return _TRAINED[memo]


def check_channels(expected: int, got: int, method: str, conf: AttackerConfig) -> None:
    """The audited features must have the fixed attacker's input channels (descriptor dim + 1 [+ 1])."""
    if expected != got:
        raise ConfigError(
            f"attack=fixed: the attacker reads {conf.attacker_label} features ({expected - 1 - conf.with_score}-dim "
            f"descriptors) but {method} has {got - 1 - conf.with_score}-dim ones: give every compared method the "
            "attacker's descriptor (compare_overrides={descriptor: ...}), or benchmark.attack=adaptive"
        )


def reset() -> None:
    """Forget the fixed attacks trained in this process (their checkpoints stay on disk)."""
    _TRAINED.clear()
