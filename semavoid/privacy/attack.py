"""The inversion attack of the ``privacy`` benchmark: trained once per budget and feature method, then reused
while the settings, features and attack images it was trained with stay the same."""

from __future__ import annotations

import json
import logging
import warnings
from dataclasses import asdict
from pathlib import Path

import lightning as L
import torch
from torch.utils.data import DataLoader

from .config import AttackConfig, PrivacyConfig
from .inversion import InversionModule, SparseFeatureDataset
from .perceptual import PerceptualLoss

log = logging.getLogger("semavoid.eval")

__all__ = ["AUDIT_ONLY", "attack_key", "train_attack"]

# settings that change what is audited, not the attack: they stay out of the attack checkpoint's key
AUDIT_ONLY = ("grid_images", "probes", "yolo_weights", "yolo_confidence", "yolo_device", "cpu_nms_fallback",
              "reuse_attack", "prw_full_frames",
              "num_audit", "audit_images", "audit_masks", "mask_values", "prw_root", "reid")  # fmt: skip


def attack_key(conf: PrivacyConfig, fraction: float | list[float], scale: float, features: str) -> str:
    """The identity of an attack: every setting that shapes it, the budget ``fraction`` (the list of them for a
    fixed attacker of every budget), the feature ``scale`` and the feature method's identity (``features``, its
    JSON), as one JSON string."""
    attack_conf = {k: v for k, v in asdict(conf).items() if k not in AUDIT_ONLY}
    if conf.attack != "fixed":  # the attacker's own method is not used then
        attack_conf = {k: v for k, v in attack_conf.items() if not k.startswith("attacker_")}
    if conf.perceptual_weight == 0:  # its file and layers change nothing then
        attack_conf = {k: v for k, v in attack_conf.items() if not k.startswith("perceptual_")}
    return json.dumps({"conf": attack_conf, "fraction": fraction, "scale": scale, "features": features},
                      sort_keys=True, default=str)  # fmt: skip


def train_attack(
    train: SparseFeatureDataset, conf: AttackConfig, ckpt: Path, key: str, perceptual: PerceptualLoss | None
) -> InversionModule:
    """Train the attack, or reuse the checkpoint made with exactly the same settings, features and data."""
    channels = train[0]["features"].shape[0]
    key_file = ckpt.with_suffix(".json")
    if conf.reuse_attack and ckpt.is_file() and key_file.is_file() and key_file.read_text() == key:
        log.info("privacy: reusing the attack %s", ckpt)
        return InversionModule.load_from_checkpoint(ckpt, weights_only=True).eval()
    torch.manual_seed(conf.seed)  # the same attack for the same settings: reproducible audits
    module = InversionModule(
        channels, conf.base_channels, conf.depth, conf.lr, 0.0, conf.perceptual_weight, conf.refine
    )
    module.set_perceptual(perceptual)
    trainer = L.Trainer(
        max_steps=conf.steps, accelerator=conf.accelerator, logger=False, enable_checkpointing=False,
        enable_progress_bar=False, enable_model_summary=False, limit_val_batches=0, default_root_dir=str(ckpt.parent),
    )  # fmt: skip
    loader = DataLoader(
        train, batch_size=conf.batch_size, shuffle=True, drop_last=len(train) > conf.batch_size,
        generator=torch.Generator().manual_seed(conf.seed),
    )  # fmt: skip
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", ".*does not have many workers.*")
        warnings.filterwarnings("ignore", ".*no `val_dataloader`.*")  # the attack trains on every image it has
        trainer.fit(module, loader)
    ckpt.parent.mkdir(parents=True, exist_ok=True)
    trainer.save_checkpoint(ckpt, weights_only=True)  # the attack is reused, never resumed
    key_file.write_text(key)
    return module.eval().cpu()
