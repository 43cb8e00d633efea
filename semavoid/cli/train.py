"""``semavoid``: train a student to avoid classes (``semavoid +recipe=demo``)."""

from __future__ import annotations

import json
import logging
import pickle
import sys
import warnings
from pathlib import Path
from typing import Any

import hydra
import lightning as L
import torch
from omegaconf import DictConfig, OmegaConf

from ..config import MetricsConfig, StudentConfig, section, validate_train_config
from ..data.augment import BatchAugment
from ..detectors import build_detector
from ..detectors.io import extract_state_dict, read_state_dict, weights_module
from ..detectors.loading import spec_sidecar
from ..detectors.registry import detector_spec_without_weights
from ..distill.checkpoint_io import AtomicCheckpointIO
from ..distill.module import DistillationModule
from ..errors import ConfigError, DataError, MissingResourceError, SemavoidError
from ..eval.summary import format_summary, write_summary
from .common import ensure_writable, instantiate_config, report_and_exit

log = logging.getLogger("semavoid")

__all__ = ["train", "main"]


def _resume_path(ckpt_path: str | None, out_dir: Path) -> str | None:
    """The checkpoint to resume from: a file, or ``last`` = ``<output_dir>/checkpoints/last.ckpt``; checked now."""
    if ckpt_path is None:
        return None
    path = out_dir / "checkpoints" / "last.ckpt" if str(ckpt_path) == "last" else Path(str(ckpt_path))
    if not path.is_file():
        hint = (
            " (ckpt_path=last resumes the run in hydra.run.dir: pass the old run's directory)"
            if ckpt_path == "last"
            else ""
        )
        raise MissingResourceError(f"checkpoint to resume from not found: {path}{hint}")
    return str(path)


def train(cfg: DictConfig) -> dict[str, Any]:
    """Run one training from a composed config and return the held-out summary."""
    validate_train_config(cfg)
    if cfg.trainer.get("accelerator") in ("gpu", "cuda") and not torch.cuda.is_available():
        raise ConfigError(
            "this config asks for a GPU (trainer.accelerator=gpu, e.g. trainer=gpu in the Misanthrope recipes) but "
            "none is available; on a CPU add trainer=default (fp32) or trainer=default trainer.precision=bf16-mixed"
        )
    L.seed_everything(int(cfg.seed), workers=True)
    out_dir = Path(cfg.paths.output_dir)
    ensure_writable(out_dir)
    ckpt = _resume_path(cfg.get("ckpt_path"), out_dir)
    # detectors before data: a bad detector option should not wait for a COCO index to be built
    teacher = build_detector(OmegaConf.to_container(cfg.teacher, resolve=True))
    student_cfg = section(cfg.student, StudentConfig, "student")
    student_spec = OmegaConf.to_container(cfg.student.detector, resolve=True)
    student = build_detector(student_spec, load_weights=False)  # weights come from the teacher or from scratch
    datamodule = instantiate_config(cfg.data)
    module = DistillationModule(
        teacher,
        student,
        student_init=student_cfg.init,
        loss=cfg.loss,
        optim=cfg.optim,
        student_spec=student_spec,
        augment=BatchAugment(**cfg.augment),
        save_teacher=bool(cfg.get("save_teacher", False)),
    )
    callbacks = [instantiate_config(c) for c in (cfg.callbacks or {}).values() if c is not None]
    logger = instantiate_config(cfg.logger) if cfg.get("logger") else False
    trainer = L.Trainer(
        **OmegaConf.to_container(cfg.trainer, resolve=True),
        callbacks=callbacks,
        logger=logger,
        default_root_dir=str(out_dir),
        plugins=[AtomicCheckpointIO()],
    )
    # The frozen teacher is in eval mode on purpose; Lightning's warning about it is noise here.
    warnings.filterwarnings("ignore", message=r".*module\(s\) in eval mode.*")
    warnings.filterwarnings("ignore", message=r".*overridden `on_after_batch_transfer`.*")
    try:
        trainer.fit(module, datamodule=datamodule, ckpt_path=ckpt, weights_only=True)
    except pickle.UnpicklingError as exc:
        raise DataError(
            f"refusing to resume from {ckpt}: it holds objects that only arbitrary unpickling could load "
            f"(torch.load with weights_only=True said: {str(exc)[:300]})"
        ) from None

    best = getattr(trainer.checkpoint_callback, "best_model_path", "") if trainer.checkpoint_callback else ""
    if best and Path(best).is_file():
        module.student.load_state_dict(extract_state_dict(read_state_dict(best)))
        log.info("summary uses the best checkpoint by val/kl: %s", best)
    if not trainer.is_global_zero:
        return {}
    if cfg.get("export_student", True):
        torch.save(weights_module(module.student).state_dict(), out_dir / "student.pt")
        # the architecture beside the weights, so semavoid.load_detector("student.pt") needs nothing else
        spec_sidecar(out_dir / "student.pt").write_text(json.dumps(detector_spec_without_weights(student_spec)) + "\n")
    metrics = section(cfg.metrics, MetricsConfig, "metrics")
    summary = write_summary(
        out_dir,
        module.teacher,
        module.student,
        datamodule.summary_dataloader(),
        avoid=list(datamodule.avoid),
        ks=metrics.ks,
        k=metrics.k,
        nms=metrics.nms,
        border=metrics.border,
        radius=metrics.kept_radius,
        max_batches=cfg.summary.max_batches,
        device=trainer.strategy.root_device,  # Lightning moved the module back to the CPU after fit
        extra={"global_step": int(trainer.global_step), "seed": int(cfg.seed)},
    )
    print(format_summary(summary))
    print(f"wrote {out_dir / 'summary.json'}, avoidance_curve.png, overlays.png")
    return summary


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def _hydra_main(cfg: DictConfig) -> float | None:
    try:
        summary = train(cfg)
    except SemavoidError as exc:
        report_and_exit("semavoid", exc)
    value = summary.get("student_on_mask") if summary else None
    log.debug("summary: %s", json.dumps(summary))
    return value  # the objective of a sweep (Optuna-style sweepers minimise it)


def main() -> None:
    """Console-script entry point (``semavoid export ...`` is the export subcommand)."""
    if len(sys.argv) > 1 and sys.argv[1] == "export":
        from .export import main as export_main

        export_main(sys.argv[2:])
        return
    _hydra_main()


if __name__ == "__main__":
    main()
