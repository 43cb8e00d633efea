"""The ``>>>`` examples in the docstrings of the public API run as written (doctest, in this process)."""

from __future__ import annotations

import doctest
import io

import pytest

import semavoid

EXAMPLES = ["load_detector", "select_keypoints", "masked_distillation_kl", "Detector", "MaskSource"]


@pytest.mark.parametrize("name", EXAMPLES)
def test_the_example_in_the_docstring_runs(name):
    obj = getattr(semavoid, name)
    tests = [t for t in doctest.DocTestFinder(recurse=False).find(obj, name, globs={}) if t.examples]
    assert len(tests) == 1 and len(tests[0].examples) >= 4, f"semavoid.{name} has no >>> example"
    report = io.StringIO()
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    result = runner.run(tests[0], out=report.write)
    assert result.failed == 0 and result.attempted == len(tests[0].examples), report.getvalue()
