"""Ablations of a training run: the same config with a few overrides, trained after it into sub-folders, and their
student figures added to the run's ``summary.json`` under ``<name>_*``."""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..config import TrainConfig, TrainPlan
from ..eval.summary.matching_check import format_matching

log = logging.getLogger("semavoid")

__all__ = ["run_ablations", "ablation_figures"]

# the student's side of a summary (the teacher's figures are the main run's)
_STUDENT_KEYS = ("kept_unmasked", "reduction")


def ablation_figures(name: str, summary: dict[str, Any]) -> dict[str, Any]:
    """An ablation's student figures renamed for the main summary: ``student_X`` -> ``<name>_X`` (``student_on_mask``,
    ``student_mma@3`` ...), ``kept_unmasked`` / ``reduction`` -> ``<name>_kept_unmasked`` / ``<name>_reduction``."""
    out = {f"{name}_{k.removeprefix('student_')}": v for k, v in summary.items() if k.startswith("student_")}
    return out | {f"{name}_{k}": summary[k] for k in _STUDENT_KEYS if k in summary}


def run_ablations(
    plan: TrainPlan, summary: dict[str, Any], out_dir: Path, train: Callable[[TrainConfig], dict[str, Any]]
) -> dict[str, Any]:
    """Train every ablation of ``plan`` (its run with the overrides of ``ablations``, into ``out_dir/<name>``)
    with ``train``, add its figures (:func:`ablation_figures`) and ``ablations: {name: overrides}`` to
    ``summary`` and rewrite ``out_dir/summary.json``. Returns the summary (unchanged without ablations; on DDP
    processes other than rank 0, whose ``summary`` is empty, the ablations are trained and nothing is written)."""
    runs = plan.ablations
    if not runs:
        return summary
    done = {}
    for name, run in runs.items():
        overrides = list((plan.run.ablations or {})[name])
        log.info("ablation %s (%s) into %s", name, " ".join(overrides), run.paths.output_dir)
        summary = summary | ablation_figures(name, train(run))
        done[name] = overrides
    if not summary:  # a DDP process other than rank 0: it trained its share, rank 0 writes
        return summary
    summary["ablations"] = done
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    print(format_matching(summary, ("teacher", "student", *runs)))
    print(f"ablations {', '.join(runs)} added to {out_dir / 'summary.json'}")
    return summary
