"""The end of an ablation sweep: a Hydra callback (``hydra.callbacks.ablation_table`` in ``conf/config.yaml``)
that checks a sweep over the ``ablation`` group when it starts and writes its table when it ends
(:func:`~semavoid.pipelines.ablations.write_ablation_table`).

``python -m semavoid.cli.sweep SWEEP_DIR`` rewrites the table of a sweep folder, e.g. one whose sweep stopped
part-way (the jobs without a ``summary.json`` are listed as missing).
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from ..config import parse_train_config
from ..errors import ConfigError, SemavoidError
from ..pipelines.ablations import MAIN, check_ablation, write_ablation_table
from .common import report_and_exit

log = logging.getLogger("semavoid")

__all__ = ["AblationTable", "swept", "main"]


def swept(hydra_cfg: DictConfig) -> dict[str, list[str]]:
    """The swept keys of a multirun and their values, as Hydra's basic sweeper reads them: ``hydra.sweeper.params``
    then the command line's overrides (the later of two for one key wins)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    params = OmegaConf.select(hydra_cfg, "sweeper.params") or {}
    args = [f"{k}={v}" for k, v in params.items()] + list(OmegaConf.select(hydra_cfg, "overrides.task") or [])
    last = {o.get_key_element(): o for o in OverridesParser.create().parse_overrides(args)}
    return {key: list(o.sweep_string_iterator()) for key, o in last.items() if o.is_sweep_override()}


class AblationTable(Callback):
    """A sweep over ``ablation`` (``-m ablation=none,naive``, or a recipe's ``hydra.sweeper.params``): refused at its
    start where another key is swept too (the table holds one job per ablation) or an ablation's keys are not what
    its job would train (:func:`~semavoid.pipelines.ablations.check_ablation`); at its end ``<sweep dir>/summary.json``
    and ``ablations.md`` are written and the table printed. Every other sweep, and every single run, is left alone."""

    def __init__(self) -> None:
        self.names: list[str] = []

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        """Check the sweep's ablations before any of them trains."""
        sweeps = swept(config.hydra)
        self.names = sweeps.pop("ablation", [])
        if self.names in ([], [MAIN]):
            self.names = []
            return
        try:
            if sweeps:
                raise ConfigError(
                    f"ablation={','.join(self.names)} is swept with {', '.join(sweeps)}: the ablation table holds one "
                    "job per ablation; run one sweep per value of the other keys"
                )
            for name in self.names:
                job = _job_config(config, name)
                check_ablation(job, name, config.hydra.runtime.config_sources)
                parse_train_config(job)
        except SemavoidError as exc:
            report_and_exit("semavoid", exc)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        """Write and print the sweep's ablation table."""
        if not self.names:
            return
        sweep_dir = Path(config.hydra.sweep.dir)
        print(write_ablation_table(sweep_dir, self.names), end="")
        print(f"ablation table ({', '.join(self.names)}) in {sweep_dir / 'ablations.md'} and summary.json")


def _job_config(config: DictConfig, name: str) -> DictConfig:
    """The config the job of ablation ``name`` will train, composed now (the sweep's other overrides as given)."""
    from hydra import compose
    from hydra.errors import HydraException

    task = [o for o in config.hydra.overrides.task if str(o).split("=")[0].lstrip("+~") != "ablation"]
    try:
        return compose(config.hydra.job.config_name, overrides=[*task, f"ablation={name}", "paths.output_dir=."])
    except HydraException as exc:
        raise ConfigError(f"ablation={name}: {str(exc).splitlines()[0]}") from None


def main(argv: list[str] | None = None) -> None:
    """``python -m semavoid.cli.sweep SWEEP_DIR [NAME ...]``: (re)write the ablation table of a sweep folder; the
    names (default: the jobs found there, ``none`` first) are the rows expected."""
    args = sys.argv[1:] if argv is None else argv
    if not args:
        print("usage: python -m semavoid.cli.sweep SWEEP_DIR [ABLATION ...]", file=sys.stderr)
        sys.exit(2)
    print(write_ablation_table(args[0], args[1:] or [MAIN]), end="")


if __name__ == "__main__":
    main()
