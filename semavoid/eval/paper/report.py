"""The paper's tables in the paper's layout, a "paper" column beside a "semavoid" column for every cell, filled from
the ``comparison.json`` / ``results.json`` that ``semavoid-eval`` writes (``semavoid-paper-table``)."""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import ConfigError, DataError, MissingResourceError
from ...features.semantic_filter import ORACLE_TAG
from .tables import ANY, PAPER_TABLES, TABLE_ALIASES, PaperTable

__all__ = ["read_results", "paper_table", "table_names", "average_rank"]


def table_names() -> list[str]:
    """Every name :func:`paper_table` takes: ``fig2``, ``table1``..``table5`` and their aliases (``hpatches``...)."""
    return [*PAPER_TABLES, *TABLE_ALIASES]


def read_results(paths: Path | str | Sequence[Path | str]) -> dict[str, dict[str, Any]]:
    """``{method label: flat results}`` from ``semavoid-eval`` output folders (or their json files), merged.

    A folder gives its ``comparison.json`` (a ``compare`` run) or else its ``results.json`` (one method).
    """
    paths = [paths] if isinstance(paths, str | Path) else list(paths)
    out: dict[str, dict[str, Any]] = {}
    for path in map(Path, paths):
        if path.is_dir():
            path = next((p for p in (path / "comparison.json", path / "results.json") if p.is_file()), path)
        if not path.is_file():
            raise MissingResourceError(
                f"no comparison.json or results.json in {path}; run semavoid-eval there first (hydra.run.dir={path})"
            )
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise DataError(f"cannot read {path}: {exc}") from None
        found = {str(data.get("method", path.parent.name)): data} if "benchmark" in data else data
        for label, flat in found.items():
            if not isinstance(flat, dict) or "benchmark" not in flat:
                raise DataError(f"{path}: {label!r} is not a semavoid-eval result (no 'benchmark' key)")
            if label in out:
                raise ConfigError(f"method {label!r} is in two of the results given ({path}); keep one")
            out[label] = flat
    return out


def _norm(name: str) -> str:
    return re.sub(r"[^a-z0-9+]", "", name.lower())


def _match(table: list[PaperTable], results: Mapping[str, Any], methods: Mapping[str, str]) -> dict[str, str]:
    """``{paper method: semavoid label}``: ``methods`` first, else the label equal up to case and punctuation."""
    paper = list(dict.fromkeys(c.method for t in table for _, cells in t.rows for c in cells if c.method != ANY))
    bad = sorted(set(methods) - set(paper))
    if bad:
        raise ConfigError(f"unknown paper method(s) {bad} in the mapping; this table has {paper}")
    missing = sorted(label for label in methods.values() if label not in results)
    if missing:
        raise ConfigError(f"no results for {missing}; the results hold {sorted(results)}")
    out = {}
    for name in paper:
        same = [label for label in results if _norm(label) == _norm(name)]
        if name in methods or same:
            out[name] = methods.get(name) or same[0]
    return out


def average_rank(scores: Mapping[str, Sequence[float]]) -> dict[str, float]:
    """Mean over columns of each method's rank (1 = highest; ties share the better rank), as the paper's Table 4.

    Args:
        scores: ``{method: (C,) values}``; NaN where a method has no value: that column is left out of its mean
            (NaN when it has none) and it ranks no one there.
    """
    names = list(scores)
    arr = np.array([scores[n] for n in names], np.float64).reshape(len(names), -1)
    ranks = 1.0 + (arr[None, :, :] > arr[:, None, :]).sum(1)  # [i, c]: 1 + how many beat method i in column c
    have = np.isfinite(arr)
    return {n: float(ranks[i][have[i]].mean()) if have[i].any() else float("nan") for i, n in enumerate(names)}


def _with_ranks(table: PaperTable, results: dict[str, dict], matched: Mapping[str, str]) -> dict[str, dict]:
    """Table 4: each ranked method's ``avg_rank`` over the scenes, among the ranked methods present."""
    present = {m: matched[m] for m in table.ranked if m in matched}
    if not present:
        return results
    keys = [c.key for c in table.rows[0][1] if c.key != "avg_rank"]
    nan = float("nan")
    scores = {m: [float(results[label].get(k, nan)) for k in keys] for m, label in present.items()}
    out = dict(results)
    for m, rank in average_rank(scores).items():
        out[present[m]] = {**results[present[m]], "avg_rank": rank}
    return out


def _ours(results: Mapping[str, Mapping], matched: Mapping[str, str], method: str, key: str) -> Any:
    if method == ANY:
        return next((r[key] for r in results.values() if r.get(key) is not None), None)
    label = matched.get(method)
    return None if label is None else results[label].get(key)


def _fmt(value: Any, scale: float = 1.0) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    if isinstance(value, str):
        return value
    return f"{scale * float(value):.2f}"


def _render(table: PaperTable, results: dict[str, dict], matched: Mapping[str, str]) -> list[str]:
    if table.ranked:
        results = _with_ranks(table, results, matched)
    head = [table.row_header] + [f"{c} {side}" for c in table.columns for side in ("paper", "semavoid")]
    lines = [f"### {table.title}", "", "| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    for label, cells in table.rows:
        row = [label]
        for c in cells:
            row += [_fmt(c.paper), _fmt(_ours(results, matched, c.method, c.key), c.scale)]
        lines.append("| " + " | ".join(row) + " |")
    return lines + [""] + [f"- {n}" for n in table.notes]


def paper_table(name: str, results: Mapping[str, Mapping[str, Any]], methods: Mapping[str, str] | None = None) -> str:
    """The paper's table ``name`` (``fig2``, ``table1``..``table5``, or ``avoidance``, ``yolo``, ``reid``,
    ``hpatches``, ``imc``, ``wildslam``) as Markdown, the paper's numbers beside semavoid's.

    Args:
        name: the table.
        results: ``{method label: flat results}`` (:func:`read_results`), all of the table's benchmark.
        methods: ``{paper method name: semavoid label}`` where the labels differ (e.g. ``{"DeDoDe": "DeDoDe-L"}``);
            others match up to case and punctuation (``Misanthrope_s`` ~ ``misanthrope-s``).
    """
    key = TABLE_ALIASES.get(name, name)
    if key not in PAPER_TABLES:
        raise ConfigError(f"unknown paper table {name!r}; valid: {table_names()}")
    tables = PAPER_TABLES[key]
    bench = tables[0].benchmark
    other = sorted({str(r.get("benchmark")) for r in results.values()} - {bench})
    if other:
        run = f"semavoid-eval +benchmark={tables[0].preset or bench}"
        raise ConfigError(f"{tables[0].title.split(':')[0]} needs {bench} results ({run}), got {other}")
    matched = _match(tables, results, dict(methods or {}))
    results = {k: dict(v) for k, v in results.items()}
    lines = []
    for t in tables:
        lines += _render(t, results, matched) + [""]
    paper_methods = list(dict.fromkeys(c.method for t in tables for _, cs in t.rows for c in cs if c.method != ANY))
    unmatched = [m for m in paper_methods if m not in matched]
    extra = sorted(set(results) - set(matched.values()))
    oracle = [f"{m} = {label}" for m, label in matched.items() if label.endswith(ORACLE_TAG)]
    if oracle:
        lines.append(f"Oracle rows, +SN on the ground-truth masks and not the paper's YOLOv8-seg: {', '.join(oracle)}.")
    if unmatched:
        lines.append(f"No semavoid result for: {', '.join(unmatched)} (name one with --method PAPER=LABEL).")
    if extra:
        lines.append(f"semavoid methods not in the paper's table: {', '.join(extra)}.")
    return "\n".join(lines).rstrip() + "\n"
