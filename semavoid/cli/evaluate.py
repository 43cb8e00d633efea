"""``semavoid-eval``: run a benchmark for one feature method, or compare several in one table.

semavoid-eval +benchmark=hpatches features=sift benchmark.root=DIR hydra.run.dir=OUT
semavoid-eval +benchmark=avoidance benchmark.source=synthetic 'compare=[demo_teacher,demo_teacher+SN,demo_student]'
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from ..errors import SemavoidError
from ..pipelines.evaluate import evaluate
from .common import report_and_exit, run_app

__all__ = ["evaluate", "main"]


@hydra.main(version_base="1.3", config_path="../conf", config_name="eval")
def _hydra_main(cfg: DictConfig) -> None:
    try:
        evaluate(cfg)
    except SemavoidError as exc:
        report_and_exit("semavoid-eval", exc)


def main() -> None:
    """Console-script entry point."""
    run_app("semavoid-eval", _hydra_main)


if __name__ == "__main__":
    main()
