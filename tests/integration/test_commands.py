"""Every console command is a Hydra app: its ``--help`` composes its config and lists its groups or its options."""

from __future__ import annotations

import importlib
import subprocess
import sys
import tomllib

import pytest

from tests.conftest import REPO

SCRIPTS = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]


@pytest.mark.parametrize("script", sorted(SCRIPTS))
def test_help_lists_the_groups_or_the_options(script, tmp_path, monkeypatch, capsys):
    module, _, function = SCRIPTS[script].partition(":")
    main = getattr(importlib.import_module(module), function)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [script, "--help"])
    with pytest.raises(SystemExit) as done:  # the console script as installed, in this process
        main()
    out = capsys.readouterr().out
    assert done.value.code == 0
    assert "== Configuration groups ==" in out or out.startswith(f"{script}: ")
    assert "\n== Config" in out or "\n== Options" in out  # then the composed config, key by key
    assert not list(tmp_path.iterdir())  # --help writes nothing


@pytest.mark.slow
def test_semavoid_map_names_its_required_feature_method(tmp_path):
    res = subprocess.run(["semavoid-map", f"images={tmp_path}"], capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 2 and res.stderr.startswith("semavoid-map: error: set features=NAME")
