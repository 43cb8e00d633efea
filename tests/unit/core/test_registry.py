"""The one plug-in mechanism: a registry per kind, names checked, plug-ins from the entry-point group
``semavoid.<kind>s`` loaded once on the first unknown name, a broken plug-in logged and skipped."""

from __future__ import annotations

import logging
import sys
import types
from importlib.metadata import EntryPoint

import numpy as np
import pytest

import semavoid.registry as registry_module
from semavoid.errors import ConfigError
from semavoid.masks import SyntheticMaskSource
from semavoid.masks.base import MASK_SOURCES, MaskSource, build_mask_source
from semavoid.registry import Registry


class Base:
    pass


class Member(Base):
    def __init__(self, size: int = 1):
        self.size = size


def _entry_points(monkeypatch, eps: list[EntryPoint]) -> list[str]:
    """Serve ``eps`` as every entry-point group; returns the groups asked for."""
    asked: list[str] = []

    def fake(group: str) -> list[EntryPoint]:
        asked.append(group)
        return [ep for ep in eps if ep.group == group]

    monkeypatch.setattr(registry_module, "entry_points", fake)
    return asked


def test_names_are_checked_and_listed():
    reg: Registry[type[Base]] = Registry("widget", Base)
    assert reg.group == "semavoid.widgets" and reg.register("one")(Member) is Member
    assert dict(reg) == {"one": Member} and "one" in reg and "two" not in reg
    reg.add("one", Member)  # the same definition again (a reloaded module) is no conflict
    with pytest.raises(ValueError, match="widget name 'one' is already registered to .*Member"):
        reg.add("one", type("Other", (Base,), {}))
    with pytest.raises(TypeError, match="is not a tests.unit.core.test_registry.Base subclass"):
        reg.add("int", int)
    with pytest.raises(ConfigError, match="unknown widget 'tow'; registered widgets: one"):
        reg.lookup("tow")


def test_a_config_names_a_member_or_a_target_and_options_are_checked():
    reg: Registry[type[Base]] = Registry("widget", Base)
    reg.add("one", Member)
    assert reg.build({"name": "one", "size": 3}).size == 3
    assert reg.resolve({"_target_": "tests.unit.core.test_registry.Member", "size": 2}) == (Member, {"size": 2})
    with pytest.raises(
        ConfigError, match=r"widget Member got unknown option\(s\) \['szie'\]; valid options: \['size'\]"
    ):
        reg.build({"name": "one", "szie": 3})
    with pytest.raises(ConfigError, match="exactly one of 'name' or '_target_'"):
        reg.build({"size": 3})
    with pytest.raises(ConfigError, match="'builtins.dict' is not a tests.unit.core.test_registry.Base subclass"):
        reg.resolve({"_target_": "builtins.dict"})


def test_plugins_load_once_on_the_first_unknown_name_and_a_broken_one_is_skipped(monkeypatch, caplog):
    plugin = types.ModuleType("semavoid_test_plugin")

    class Plugged(Base):
        pass

    plugin.Plugged = Plugged
    plugin.register = lambda: None
    monkeypatch.setitem(sys.modules, "semavoid_test_plugin", plugin)
    reg: Registry[type[Base]] = Registry("widget", Base)
    asked = _entry_points(
        monkeypatch,
        [
            EntryPoint("plugged", "semavoid_test_plugin:Plugged", "semavoid.widgets"),
            EntryPoint("broken", "semavoid_no_such_module", "semavoid.widgets"),
            EntryPoint("other", "semavoid_test_plugin:Plugged", "semavoid.gadgets"),
        ],
    )
    reg.add("one", Member)
    assert reg.lookup("one") is Member and asked == []  # a known name imports nothing
    with caplog.at_level(logging.WARNING, "semavoid"):
        assert reg.lookup("plugged") is Plugged  # a member named by the entry point is registered under its name
    assert "widget plug-in broken (semavoid_no_such_module) failed to load" in caplog.text
    with pytest.raises(ConfigError, match="registered widgets: one, plugged"):
        reg.lookup("other")
    assert asked == ["semavoid.widgets"]  # once per process


def test_every_kind_has_its_group():
    from semavoid.detectors import DETECTORS
    from semavoid.eval.core.registry import BENCHMARKS
    from semavoid.eval.matching.matchers import MATCHERS
    from semavoid.features import FEATURE_METHODS

    groups = {r.kind: r.group for r in (DETECTORS, MASK_SOURCES, FEATURE_METHODS, MATCHERS, BENCHMARKS)}
    assert groups == {
        "detector": "semavoid.detectors", "mask source": "semavoid.masks", "feature method": "semavoid.features",
        "matcher": "semavoid.matchers", "benchmark": "semavoid.benchmarks",
    }  # fmt: skip


def test_mask_sources_build_by_name_or_target():
    by_name = build_mask_source({"name": "synthetic", "avoid": ["car"], "dilate": 1})
    by_target = build_mask_source({"_target_": "semavoid.masks.SyntheticMaskSource", "avoid": ["car"], "dilate": 1})
    assert isinstance(by_name, SyntheticMaskSource) and by_name.identity() == by_target.identity()
    labels = np.array([[0, 2]], np.uint8)
    assert by_name({"labels": labels, "height": 1, "width": 2}).tolist() == [[True, True]]
    assert set(MASK_SOURCES) >= {"synthetic", "coco", "folder", "background", "segnet"}
    assert all(issubclass(cls, MaskSource) for cls in MASK_SOURCES.values())
    with pytest.raises(ConfigError, match="unknown mask source 'sam'; registered mask sources: background, coco"):
        build_mask_source({"name": "sam", "avoid": []})
