"""The table of an ablation sweep (``semavoid -m +recipe=demo_shared ablation=none,naive``): every job is one
training run; this gathers their ``summary.json`` into the sweep folder's ``summary.json`` (the main run's figures,
each ablation's student figures as ``<name>_*``) and ``ablations.md``.

The choice ``none`` of the ``ablation`` group is the main run; any other choice names an ablation, whose
overrides are the keys its file (``conf/ablation/<name>.yaml``) sets.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from importlib import resources
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, ListConfig, OmegaConf

from ..errors import ConfigError

log = logging.getLogger("semavoid")

__all__ = [
    "MAIN",
    "AblationJob",
    "ablation_figures",
    "ablation_overrides",
    "ablation_settings",
    "check_ablation",
    "ablation_summary",
    "format_ablation_table",
    "sweep_jobs",
    "write_ablation_table",
]

MAIN = "none"  # the ablation choice of the main run
# the student's side of a summary (the teacher's figures are the main run's)
_STUDENT_KEYS = ("kept_unmasked", "reduction")
_HELD_OUT = ("on_mask", "kept_unmasked", "reduction")


@dataclass(frozen=True)
class AblationJob:
    """One job of an ablation sweep: its ablation choice, the ``key=value`` overrides that choice sets, its folder
    and its ``summary.json`` (None where the job failed, did not run or wrote none)."""

    name: str
    overrides: list[str]
    path: Path | None
    summary: dict[str, Any] | None


def ablation_figures(name: str, summary: Mapping[str, Any]) -> dict[str, Any]:
    """An ablation's student figures renamed for the main summary: ``student_X`` -> ``<name>_X`` (``student_on_mask``,
    ``student_mma@3`` ...), ``kept_unmasked`` / ``reduction`` -> ``<name>_kept_unmasked`` / ``<name>_reduction``."""
    out = {f"{name}_{k.removeprefix('student_')}": v for k, v in summary.items() if k.startswith("student_")}
    return out | {f"{name}_{k}": summary[k] for k in _STUDENT_KEYS if k in summary}


def _leaves(node: Any, prefix: str = "") -> Iterable[tuple[str, Any]]:
    if isinstance(node, Mapping) and node:
        for key, value in node.items():
            yield from _leaves(value, f"{prefix}{key}.")
    elif prefix:
        yield prefix[:-1], node


def ablation_settings(name: str, sources: Sequence[Mapping[str, Any]]) -> dict[str, Any] | None:
    """The dotted keys and values the file ``ablation/<name>.yaml`` sets, found as Hydra finds it: in the first of
    ``sources`` (``hydra.runtime.config_sources``: ``pkg`` and ``file`` schemas) holding it; None where none does."""
    for source in sources:
        base = str(source.get("path") or "")
        if source.get("schema") == "pkg":
            file: Any = resources.files(base.replace("/", ".")) / "ablation" / f"{name}.yaml"
        elif source.get("schema") == "file":
            file = Path(base) / "ablation" / f"{name}.yaml"
        else:
            continue
        if file.is_file():
            conf = OmegaConf.to_container(OmegaConf.create(file.read_text()), resolve=False) or {}
            conf.pop("defaults", None)  # type: ignore[union-attr]
            return dict(_leaves(conf))
    return None


def ablation_overrides(name: str, sources: Sequence[Mapping[str, Any]]) -> list[str]:
    """What ``ablation/<name>.yaml`` sets as ``key=value`` overrides (values as YAML; [] where no file is found)."""
    settings = ablation_settings(name, sources) or {}
    return [f"{k}={v if isinstance(v, str) else json.dumps(v)}" for k, v in settings.items()]


def _plain(value: Any) -> Any:
    if isinstance(value, DictConfig | ListConfig):
        return OmegaConf.to_container(value, resolve=True)
    return value.name if isinstance(value, Enum) else value


def check_ablation(cfg: DictConfig, name: str, sources: Sequence[Mapping[str, Any]]) -> None:
    """Fail unless the composed ``cfg`` holds every value the ablation ``name`` sets.

    The ``ablation`` group is composed before a ``+recipe`` and the command line's key overrides, so a key either
    sets wins over the ablation; training such a run would repeat the main run under the ablation's name.

    Raises:
        ConfigError: naming the key, the ablation's value and the composed one.
    """
    if name in ("teacher", "student"):
        raise ConfigError(f"ablation={name}: the name is taken by the table's own rows; rename the ablation file")
    for key, want in (ablation_settings(name, sources) or {}).items():
        got = _plain(OmegaConf.select(cfg, key, default=None))
        if got != want:
            raise ConfigError(
                f"ablation={name} sets {key}={want!r} but the composed config has {got!r}: a command-line override "
                f"or a +recipe's own {key} (both composed after the ablation group) wins over the ablation; drop "
                "the override, or have the recipe set the key through a config group"
            )


def sweep_jobs(sweep_dir: Path, names: Sequence[str]) -> list[AblationJob]:
    """The jobs of the sweep in ``sweep_dir`` (each job folder is found by its ``.hydra/hydra.yaml``), one per name of
    ``names`` in that order, plus any other ablation found there; a name without a folder or a ``summary.json`` has
    ``summary=None``."""
    found: dict[str, Path] = {}
    for hydra_yaml in sorted(sweep_dir.glob("*/.hydra/hydra.yaml")):
        choices = OmegaConf.load(hydra_yaml).hydra.runtime.choices
        found.setdefault(str(choices.get("ablation", MAIN)), hydra_yaml.parent.parent)
    sources = _sweep_sources(sweep_dir)
    jobs = []
    for name in [*names, *(n for n in found if n not in names)]:
        path = found.get(name)
        file = path / "summary.json" if path is not None else None
        summary = json.loads(file.read_text()) if file is not None and file.is_file() else None
        jobs.append(AblationJob(name, ablation_overrides(name, sources), path, summary))
    return jobs


def _sweep_sources(sweep_dir: Path) -> list[Any]:
    """The config search path of the sweep (from its ``multirun.yaml``); the packaged configs without one."""
    multirun = sweep_dir / "multirun.yaml"
    sources = OmegaConf.select(OmegaConf.load(multirun), "hydra.runtime.config_sources") if multirun.is_file() else None
    if sources is None:
        return [{"schema": "pkg", "path": "semavoid.conf"}]
    return list(OmegaConf.to_container(sources))  # type: ignore[arg-type]


def ablation_summary(jobs: Sequence[AblationJob]) -> dict[str, Any]:
    """The sweep's summary: the main job's (``none``), each other job's figures as ``<name>_*``
    (:func:`ablation_figures`), ``ablations: {name: overrides}`` and ``missing``: the names without a summary."""
    done = [j for j in jobs if j.summary is not None]
    main = next((j.summary for j in done if j.name == MAIN), None)
    if main is None and done:  # the teacher's figures are every job's: keep them from another one
        main = {k: v for k, v in done[0].summary.items() if k.startswith("teacher_")}  # type: ignore[union-attr]
    out = dict(main or {})
    for job in done:
        if job.name != MAIN:
            out |= ablation_figures(job.name, job.summary)  # type: ignore[arg-type]
    out["ablations"] = {j.name: j.overrides for j in jobs if j.name != MAIN}
    missing = [j.name for j in jobs if j.summary is None]
    if missing:
        out["missing"] = missing
    return out


def _role_figures(summary: Mapping[str, Any], role: str) -> dict[str, Any]:
    own = {k.removeprefix(f"{role}_"): v for k, v in summary.items() if k.startswith(f"{role}_")}
    if role == "student":
        own |= {k: summary[k] for k in _STUDENT_KEYS if k in summary}
    return own


def _cell(column: str, value: Any) -> str:
    if not isinstance(value, int | float) or isinstance(value, bool):
        return "" if value is None else str(value)
    return f"{value:.3g}x" if column == "reduction" else f"{100 * value:.3g}%"


def format_ablation_table(summary: Mapping[str, Any], names: Sequence[str]) -> str:
    """A Markdown table of the sweep's summary: one row for the teacher, the main run's student and each ablation
    of ``names``; columns the held-out figures (on-mask fraction, kept, reduction) and the matching ones present. A
    name in ``summary["missing"]`` gets a row that says so."""
    missing = set(summary.get("missing", ()))
    roles = ["teacher", "student", *(n for n in names if n != MAIN)]
    figures = {r: _role_figures(summary, r) for r in roles}
    matching = dict.fromkeys(k for f in figures.values() for k in f if "@" in k)
    columns = [c for c in (*_HELD_OUT, *matching) if any(c in f for f in figures.values())]
    lines = ["| run | " + " | ".join(columns) + " |", "|---|" + "---:|" * len(columns)]
    for role in roles:
        name = MAIN if role == "student" else role
        if name in missing:
            lines.append(f"| {role} | missing: no summary.json |" + " |" * max(len(columns) - 1, 0))
        elif role != "teacher" or figures[role]:
            cells = [_cell(c, figures[role].get(c)) for c in columns]
            lines.append(f"| {role} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_ablation_table(sweep_dir: str | Path, names: Sequence[str] = (MAIN,)) -> str:
    """Gather the sweep in ``sweep_dir`` (:func:`sweep_jobs`, :func:`ablation_summary`), write its ``summary.json``
    and ``ablations.md`` there and return the table (:func:`format_ablation_table`)."""
    sweep_dir = Path(sweep_dir)
    jobs = sweep_jobs(sweep_dir, names)
    summary = ablation_summary(jobs)
    table = format_ablation_table(summary, [j.name for j in jobs])
    (sweep_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    (sweep_dir / "ablations.md").write_text(table)
    for name in summary.get("missing", ()):
        log.warning("ablation %s: no summary.json in %s", name, sweep_dir)
    return table
