"""The test suite mirrors the package: tests/unit/<subpackage>/ for one subpackage's code (tests/unit/core/ for the
top-level modules), tests/integration/ for commands, trainings, docs and cross-package contracts."""

from __future__ import annotations

import re

from tests.conftest import REPO, TESTS

PACKAGE = REPO / "semavoid"
SUBPACKAGES = {p.parent.name for p in PACKAGE.glob("*/__init__.py")}
TEST_FILES = sorted(TESTS.rglob("test_*.py"))


def test_every_test_file_sits_under_unit_subpackage_or_integration():
    misplaced = []
    for path in TEST_FILES:
        parts = path.relative_to(TESTS).parts
        unit = len(parts) == 3 and parts[0] == "unit" and parts[1] in SUBPACKAGES | {"core"}
        if not (unit or (len(parts) == 2 and parts[0] == "integration")):
            misplaced.append(str(path.relative_to(REPO)))
    assert len(TEST_FILES) > 50 and not misplaced, f"test files outside the layout: {misplaced}"


def test_every_test_folder_is_a_package():
    # the tests import each other's helpers as tests.unit.eval.test_relpose etc., and two folders may hold one name
    folders = {path.parent for path in TEST_FILES} | {TESTS / "fixtures"}
    assert [str(f.relative_to(REPO)) for f in sorted(folders) if not (f / "__init__.py").is_file()] == []


def test_test_files_reach_the_repository_through_conftest():
    # one place (conftest.REPO, SHARED) knows where tests/ sits; a parents[N] breaks when a file moves
    climb = re.compile(r"__file__\)\.resolve\(\)\.parent")
    offenders = [str(p.relative_to(REPO)) for p in TEST_FILES if climb.search(p.read_text())]
    assert offenders == []


def test_test_files_named_in_the_docs_exist():
    named = set()
    for doc in [REPO / "README.md", *sorted((REPO / "docs").rglob("*.md"))]:
        named |= set(re.findall(r"\btests/[\w/]+\.py\b", doc.read_text()))
    assert named and sorted(n for n in named if not (REPO / n).is_file()) == []
