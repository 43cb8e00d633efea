"""``semavoid``: train a student to avoid classes (``semavoid +recipe=demo``); ``semavoid-export`` exports one."""

from __future__ import annotations

import importlib.util
import json
import logging
import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from ..errors import SemavoidError
from ..pipelines.ablations import MAIN, check_ablation
from ..pipelines.train import train
from ..utils import require
from .common import report_and_exit, run_app

log = logging.getLogger("semavoid")

__all__ = ["train", "require_extras", "main"]


def require_extras(cfg: DictConfig) -> None:
    """Import the optional packages the run will need now, not after its training; each error names its extra."""
    if OmegaConf.select(cfg, "summary.matching") is not None:
        require("skimage.data", "summary.matching (the matching figures of recipe=demo_shared)")
    logger = str(OmegaConf.select(cfg, "logger._target_", default=""))
    if logger.endswith("TensorBoardLogger") and importlib.util.find_spec("tensorboardX") is None:
        require("tensorboard", "logger=tensorboard")


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def _hydra_main(cfg: DictConfig) -> float | None:
    try:
        require_extras(cfg)
        runtime = HydraConfig.get().runtime
        check_ablation(cfg, runtime.choices.get("ablation") or MAIN, runtime.config_sources)
        summary = train(cfg)
    except SemavoidError as exc:
        report_and_exit("semavoid", exc)
    value = summary.get("student_on_mask") if summary else None
    log.debug("summary: %s", json.dumps(summary))
    return value  # the objective of a sweep (Optuna-style sweepers minimise it)


def main() -> None:
    """Console-script entry point; ``semavoid export ...``, the spelling before ``semavoid-export``, still exports."""
    if len(sys.argv) > 1 and sys.argv[1] == "export":
        from .export import main as export_main

        del sys.argv[1]
        export_main()
        return
    run_app("semavoid", _hydra_main)


if __name__ == "__main__":
    main()
