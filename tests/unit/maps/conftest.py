"""The tiny courtyard of the map tests, rendered and written once per module."""

from __future__ import annotations

import pytest

from semavoid.maps.folder import write_scene
from tests.fixtures.maps import tiny_scene


@pytest.fixture(scope="module")
def scene():
    return tiny_scene()


@pytest.fixture(scope="module")
def scene_dir(scene, tmp_path_factory):
    return write_scene(scene, tmp_path_factory.mktemp("courtyard"))
