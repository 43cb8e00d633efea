"""The typed training config: the schema in Hydra's ConfigStore is the one source of the defaults, docs/training.md
tables every key of it and every group option, a typo fails while Hydra composes, and every recipe still composes."""

from __future__ import annotations

import json
import re
import typing
from dataclasses import MISSING, fields, is_dataclass
from enum import Enum
from typing import Any

import pytest
from hydra import compose, initialize_config_module
from hydra.core.config_store import ConfigStore
from hydra.core.global_hydra import GlobalHydra
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

from semavoid.config import TrainConfig, parse_train_config
from semavoid.config.store import SCHEMAS
from tests.conftest import REPO, compose_config

DOC = REPO / "docs" / "training.md"
CONF = REPO / "semavoid" / "conf"
RECIPES = sorted({p.stem for d in (CONF / "recipe", REPO / "recipes") if d.is_dir() for p in d.glob("*.yaml")})


def _section_type(hint: Any) -> type | None:
    """The dataclass behind a field's type (``X`` or ``X | None``), or None."""
    candidates = typing.get_args(hint) if typing.get_args(hint) else (hint,)
    return next((c for c in candidates if is_dataclass(c)), None)


def schema_keys(schema: type, prefix: str = "") -> dict[str, Any]:
    """Dotted key -> default of every field of ``schema`` and of its sections (an optional section, null by default,
    is a key of its own too)."""
    hints = typing.get_type_hints(schema)
    out: dict[str, Any] = {}
    for f in fields(schema):
        key = f"{prefix}{f.name}"
        default = f.default_factory() if f.default_factory is not MISSING else f.default
        section = _section_type(hints[f.name])
        if section is None or default is None:
            out[key] = default
        if section is not None:
            out |= schema_keys(section, f"{key}.")
    return out


def render(default: Any) -> str:
    """A default as docs/training.md writes it: YAML-like (null, true, [1, 2]); ``???`` for none (required)."""
    if default is MISSING:
        return "???"
    if isinstance(default, Enum):
        return str(default.value)
    if isinstance(default, str):
        return default
    return json.dumps(list(default) if isinstance(default, tuple) else default)


def _registered() -> dict[str, type]:
    """The semavoid schemas in the ConfigStore, by name, as their dataclasses."""
    import semavoid.conf  # noqa: F401  (registers them)

    repo = ConfigStore.instance().repo
    nodes = {name.removesuffix(".yaml"): node for name, node in repo.items() if not isinstance(node, dict)}
    return {name: OmegaConf.get_type(node.node) for name, node in nodes.items() if node.provider == "semavoid"}


def _doc_section(title: str) -> str:
    text = DOC.read_text()
    start = text.index(f"\n## {title}\n")
    end = text.find("\n## ", start + 1)
    return text[start : end if end > 0 else None]


def _doc_rows(title: str, header: str) -> list[list[str]]:
    """The cells of the rows of the tables of one docs section whose header row starts with ``header``; the first
    cell, a single `code` span, without its backticks."""
    rows, inside = [], False
    for line in _doc_section(title).splitlines():
        if not line.startswith("|"):
            inside = False
        elif line.startswith(header):
            inside = True
        elif inside and not line.startswith("|---"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            assert re.fullmatch(r"`[^`]+`", cells[0]), f"docs/training.md, {title}: {line}"
            rows.append([cells[0].strip("`"), *cells[1:]])
    return rows


def test_the_store_holds_the_training_schema():
    assert _registered() == SCHEMAS == {"train_schema": TrainConfig}


def test_every_schema_key_is_documented_with_its_default_and_nothing_else():
    documented = {row[0]: row[1] for row in _doc_rows("Config reference", "| key | default |")}
    keys = {k: v for schema in _registered().values() for k, v in schema_keys(schema).items()}
    assert sorted(set(keys) - set(documented)) == [], "keys missing from docs/training.md's Config reference"
    assert sorted(set(documented) - set(keys)) == [], "docs/training.md tables keys the schema does not have"
    wrong = {k: (documented[k], render(v)) for k, v in keys.items() if documented[k] != f"`{render(v)}`"}
    assert wrong == {}, "documented default (docs, schema) differs"


def test_every_group_and_option_is_documented():
    rows = _doc_rows("Configs and recipes", "| group | options |")
    documented = {row[0]: re.findall(r"`([^`]+)`", row[1]) for row in rows}
    with initialize_config_module("semavoid.conf", version_base="1.3"):
        loader = GlobalHydra.instance().config_loader()
        groups = {g: set(loader.get_group_options(g)) for g in loader.list_groups("") if g != "hydra"}
        launchers = set(loader.get_group_options("hydra/launcher"))
    assert sorted(documented) == sorted([*groups, "hydra/launcher"])
    for group, options in groups.items():
        assert set(documented[group]) == options, f"docs/training.md, group {group}"
    assert set(documented["hydra/launcher"]) <= launchers  # Hydra's own launchers are Hydra's to document


@pytest.mark.parametrize(
    ("override", "named"),
    [
        ("loss.mass_wieght=1", "mass_wieght"),
        ("optim.lrr=1", "lrr"),
        ("optim.lr=fast", "optim.lr"),
        ("loss.mass_form=lin", "expected one of [linear, log]"),
        ("student.trainable=head", "expected one of [all, detection_head]"),
    ],
)
def test_a_typo_fails_while_composing_naming_the_key(override, named, tmp_path):
    with pytest.raises(ConfigCompositionException) as info:
        compose_config([override], str(tmp_path))
    assert named in f"{info.value} {info.value.__cause__}"


def test_a_typo_in_a_recipe_file_fails_while_composing(tmp_path):
    (tmp_path / "recipe").mkdir()
    (tmp_path / "recipe" / "typo.yaml").write_text("# @package _global_\noptim:\n  warmup_stepz: 10\n")
    with (
        initialize_config_module("semavoid.conf", version_base="1.3"),
        pytest.raises(ConfigCompositionException) as info,
    ):
        compose("config", overrides=[f"hydra.searchpath=[file://{tmp_path}]", "+recipe=typo"])
    assert "Key 'warmup_stepz' not in 'OptimConfig'" in str(info.value)


@pytest.mark.parametrize("recipe", RECIPES)
def test_every_recipe_composes_and_parses(recipe, tmp_path):
    run = parse_train_config(compose_config([f"+recipe={recipe}"], str(tmp_path)))
    assert isinstance(run, TrainConfig) and run.task_name == recipe


@pytest.mark.parametrize("group", ["loss", "optim", "student"])
def test_group_files_hold_only_what_they_change(group):
    defaults = schema_keys(TrainConfig)
    for path in sorted((CONF / group).glob("*.yaml")):
        own = OmegaConf.to_container(OmegaConf.load(path)) or {}
        same = [k for k, v in own.items() if render(defaults[f"{group}.{k}"]) == render(v)]
        assert same == [], f"{path.name} repeats the schema's defaults of {same}"
