"""One training run from a composed config: build, fit (or resume), export the student, write the summary."""

from __future__ import annotations

import json
import logging
import pickle
import warnings
import zipfile
from pathlib import Path
from typing import Any

import lightning as L
import torch
from omegaconf import DictConfig

from ..callbacks.held_out import HeldOutSummary, format_summary, run_held_out
from ..config import TrainConfig, instantiate_config, parse_train_config
from ..data.augment import BatchAugment
from ..detectors import build_detector
from ..detectors.registry import detector_spec_without_weights
from ..detectors.weights import weights_module
from ..distill.checkpoint_io import AtomicCheckpointIO
from ..distill.module import DistillationModule
from ..errors import ConfigError, DataError, MissingResourceError
from ..eval.summary.matching_check import format_matching, matching_summary
from ..io.weights import refusal_reason, spec_sidecar
from ..utils import ensure_writable

log = logging.getLogger("semavoid")

__all__ = ["train", "resume_path"]

# The frozen teacher is in eval mode on purpose, and the module moves batches itself: Lightning's notes are noise.
_QUIET = (r".*module\(s\) in eval mode.*", r".*overridden `on_after_batch_transfer`.*")


def _other_checkpoints(path: Path) -> list[Path]:
    """The intact checkpoints beside ``path``, newest first (the best-by-val/kl one among them)."""
    found = [p for p in path.parent.glob("*.ckpt") if p != path and zipfile.is_zipfile(p)]
    return sorted(found, key=lambda p: p.stat().st_mtime, reverse=True)


def _damage(path: Path) -> str | None:
    """What is unreadable in a checkpoint file, or None when it is intact.

    ``torch.save`` writes a zip archive: a truncated one has no central directory, a damaged one fails its CRCs. A
    file that is no zip is read as a legacy pickle with ``weights_only=True`` (arbitrary objects are refused there).
    """
    try:
        with zipfile.ZipFile(path) as z:
            member = z.testzip()
        return None if member is None else f"{member} unreadable"
    except (zipfile.BadZipFile, OSError):
        pass
    try:
        torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise DataError(
            f"refusing to resume from {path}: torch.load(weights_only=True) refused it ({refusal_reason(exc)})"
        ) from None
    except Exception:  # EOFError, RuntimeError from a cut archive, ...
        return "its zip directory unreadable"
    return None


def resume_path(ckpt_path: str | None, out_dir: Path) -> str | None:
    """The checkpoint to resume from: a file, or ``last`` = ``<output_dir>/checkpoints/last.ckpt``; checked now.

    Raises:
        MissingResourceError: no such file. DataError: the file is truncated or corrupt (e.g. the disk filled up
            while it was written); the message names the intact checkpoint to resume from instead.
    """
    if ckpt_path is None:
        return None
    path = out_dir / "checkpoints" / "last.ckpt" if str(ckpt_path) == "last" else Path(str(ckpt_path))
    if not path.is_file():
        hint = " (ckpt_path=last resumes the run in hydra.run.dir: pass the old run's directory)"
        raise MissingResourceError(f"checkpoint to resume from not found: {path}{hint if ckpt_path == 'last' else ''}")
    bad = _damage(path)
    if bad is not None:
        others = _other_checkpoints(path)
        instead = (
            f"resume from {others[0]} instead (ckpt_path={others[0]})"
            if others
            else "no intact checkpoint is beside it"
        )
        raise DataError(f"checkpoint {path} is truncated or corrupt ({bad}); {instead}")
    return str(path)


def _build(cfg: TrainConfig) -> tuple[DistillationModule, Any, dict[str, Any]]:
    """Detectors and the module (before data: a bad option should not wait for a COCO index), then the data."""
    teacher = build_detector(cfg.teacher)
    student_spec = cfg.student.detector
    student = build_detector(student_spec, load_weights=False)  # weights come from the teacher or from scratch
    module = DistillationModule(
        teacher,
        student,
        student_init=cfg.student.init,
        loss=cfg.loss,
        optim=cfg.optim,
        student_spec=student_spec,
        augment=BatchAugment(**vars(cfg.augment)),
        save_teacher=cfg.save_teacher,
        trainable=cfg.student.trainable,
        desc_k=cfg.metrics.k,  # val/desc_cos at the summary's keypoint budget
        desc_nms=cfg.metrics.nms,
    )
    datamodule = instantiate_config(cfg.data)  # after the module, whose checks need no dataset
    return module, datamodule, student_spec


def _fit(cfg: TrainConfig, module: DistillationModule, datamodule: Any, out_dir: Path, ckpt: str | None) -> L.Trainer:
    callbacks = [instantiate_config(c) for c in cfg.callbacks.values() if c is not None]
    logger = instantiate_config(cfg.logger) if cfg.logger else False
    trainer = L.Trainer(
        **cfg.trainer,
        callbacks=callbacks,
        logger=logger,
        default_root_dir=str(out_dir),
        plugins=[AtomicCheckpointIO()],
    )
    with warnings.catch_warnings():  # scoped: a notebook calling train() keeps its own warning filters
        for pattern in _QUIET:
            warnings.filterwarnings("ignore", message=pattern)
        try:
            trainer.fit(module, datamodule=datamodule, ckpt_path=ckpt, weights_only=True)
        except pickle.UnpicklingError as exc:
            raise DataError(
                f"refusing to resume from {ckpt}: torch.load(weights_only=True) refused it ({refusal_reason(exc)})"
            ) from None
    return trainer


def _export(module: DistillationModule, student_spec: dict[str, Any], out_dir: Path) -> None:
    torch.save(weights_module(module.student).state_dict(), out_dir / "student.pt")
    # the architecture beside the weights, so semavoid.load_detector("student.pt") needs nothing else
    spec_sidecar(out_dir / "student.pt").write_text(json.dumps(detector_spec_without_weights(student_spec)) + "\n")


def train(cfg: DictConfig) -> dict[str, Any]:
    """Run one training from a composed config and return the held-out summary (``{}`` on non-zero DDP ranks).

    The config is parsed and checked first (:func:`~semavoid.config.parse_train_config`). The student that is
    exported (``student.pt``) and summarised is the best checkpoint by validation KL. With ``summary.matching`` the
    summary adds the teacher's and the student's matching figures. Ablations are runs of their own, swept with
    ``-m ... ablation=none,NAME`` (:mod:`semavoid.pipelines.ablations` writes their table).
    """
    return _train(parse_train_config(cfg))


def _train(cfg: TrainConfig) -> dict[str, Any]:
    """One checked run: fit, export, summarise; the held-out summary (``{}`` on non-zero DDP ranks)."""
    if cfg.trainer.get("accelerator") in ("gpu", "cuda") and not torch.cuda.is_available():
        raise ConfigError(
            "this config asks for a GPU (trainer.accelerator=gpu, e.g. trainer=gpu in the Misanthrope recipes) but "
            "none is available; on a CPU add trainer=default (fp32) or trainer=default trainer.precision=bf16-mixed"
        )
    L.seed_everything(cfg.seed, workers=True)
    out_dir = Path(cfg.paths.output_dir)
    ensure_writable(out_dir)
    ckpt = resume_path(cfg.ckpt_path, out_dir)
    module, datamodule, student_spec = _build(cfg)
    trainer = _fit(cfg, module, datamodule, out_dir, ckpt)
    if not trainer.is_global_zero:
        return {}  # every process trains, rank 0 summarises
    return _summarise(cfg, module, datamodule, trainer, student_spec)


def _trained_steps(trainer: L.Trainer, out_dir: Path) -> int:
    """The run's optimizer steps. ``ddp_spawn`` trains in child processes and their step count stays there; the
    last checkpoint, written at every validation, has it."""
    last = out_dir / "checkpoints" / "last.ckpt"
    if trainer.global_step or not last.is_file():
        return int(trainer.global_step)
    return int(torch.load(last, map_location="cpu", weights_only=True).get("global_step", 0))


def _summarise(
    cfg: TrainConfig, module: DistillationModule, datamodule: Any, trainer: L.Trainer, student_spec: dict[str, Any]
) -> dict[str, Any]:
    """``trainer.test`` of the best checkpoint by validation KL on the test split (the held-out summary), then
    ``student.pt`` from the same weights, the matching check and ``summary.json``."""
    out_dir = Path(cfg.paths.output_dir)
    best = getattr(trainer.checkpoint_callback, "best_model_path", "") if trainer.checkpoint_callback else ""
    best = best if best and Path(best).is_file() else None
    if best is not None:
        log.info("summary uses the best checkpoint by %s: %s", trainer.checkpoint_callback.monitor or "step", best)
    metrics, summary_cfg = cfg.metrics, cfg.summary
    device = trainer.strategy.root_device  # Lightning moved the module back to the CPU after fit
    held_out = HeldOutSummary(
        out_dir, metrics.ks, metrics.k, nms=metrics.nms, border=metrics.border, radius=metrics.kept_radius,
        avoid=list(datamodule.avoid),
    )  # fmt: skip
    summary = run_held_out(
        module, datamodule.summary_dataloader(), held_out, device=device, ckpt_path=best,
        max_batches=summary_cfg.max_batches, logger=trainer.logger or False,
    )  # fmt: skip
    if cfg.export_student:  # the tested weights: run_held_out loaded the best checkpoint into the module
        _export(module, student_spec, out_dir)
    summary |= {"global_step": _trained_steps(trainer, out_dir), "seed": cfg.seed}
    if summary_cfg.matching is not None:
        summary |= matching_summary(out_dir, module.teacher, module.student, summary_cfg.matching, device)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    print(format_summary(summary))
    if summary_cfg.matching is not None:
        print(format_matching(summary))
    print(f"wrote {out_dir / 'summary.json'}, avoidance_curve.png, overlays.png")
    return summary
