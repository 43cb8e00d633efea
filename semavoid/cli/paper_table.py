"""``semavoid-paper-table``: one of the paper's tables in its layout, the paper's numbers beside semavoid's.

semavoid-paper-table table=hpatches results=OUT      # OUT: a semavoid-eval output folder (comparison.json ...)
semavoid-paper-table table=imc 'results=[OUT,OUT_S]' +methods.Misanthrope_s=misanthrope-scratch
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import hydra
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig

from ..errors import ConfigError, SemavoidError
from ..eval.paper.report import paper_table, read_results, table_names
from .common import options, report_and_exit, run_app

__all__ = ["PaperTableConfig", "print_table", "main"]

PROG = "semavoid-paper-table"
TABLES = (
    "fig2 | avoidance (Fig. 2), table1 | yolo, table2 | reid (privacy), table3 | hpatches, table4 | imc, "
    "table5 | wildslam (relpose)"
)


@dataclass
class PaperTableConfig:
    """Options of ``semavoid-paper-table`` (the schema of ``conf/paper_table.yaml``).

    Attributes:
        table: the table's name (:data:`TABLES`).
        results: a ``semavoid-eval`` output folder (``comparison.json`` / ``results.json``) or a list of them.
        methods: the semavoid label of each paper method whose name differs (``+methods.Misanthrope_s=misanthrope-s``).
        output: also write the table to this file.
    """

    table: str = "???"
    results: Any = "???"
    methods: dict[str, str] = field(default_factory=dict)
    output: str | None = None


ConfigStore.instance().store(name="paper_table_schema", node=PaperTableConfig)


def print_table(conf: PaperTableConfig) -> str:
    """Print the table ``conf`` asks for (and write it to ``conf.output``); return its Markdown text."""
    if conf.table not in table_names():
        raise ConfigError(f"unknown table {conf.table!r}; valid: {TABLES}")
    folders = [conf.results] if isinstance(conf.results, str) else list(conf.results)
    text = paper_table(conf.table, read_results([Path(f) for f in folders]), dict(conf.methods))
    if conf.output:
        out = Path(conf.output)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(text)
        except OSError as exc:
            raise ConfigError(f"cannot write output={out}: {exc.strerror or exc}") from None
    print(text, end="")
    return text


@hydra.main(version_base="1.3", config_path="../conf", config_name="paper_table")
def _hydra_main(cfg: DictConfig) -> None:
    try:
        print_table(options(cfg, PaperTableConfig, f"{PROG} table=hpatches results=OUT"))
    except SemavoidError as exc:
        report_and_exit(PROG, exc)


def main() -> None:
    """Console-script entry point."""
    run_app(PROG, _hydra_main)


if __name__ == "__main__":
    main()
