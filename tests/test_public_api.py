"""The public API is documented: every symbol in ``semavoid.__all__`` and every public method of its classes."""

from __future__ import annotations

import inspect

import semavoid


def _own_doc(obj) -> str:
    return (obj.__dict__.get("__doc__") if isinstance(obj, type) else obj.__doc__) or ""


def test_every_public_symbol_has_its_own_docstring():
    missing = [name for name in semavoid.__all__ if not _own_doc(getattr(semavoid, name)).strip()]
    assert not missing, f"public symbols without a docstring: {missing}"


def test_every_public_method_is_documented_here_or_by_the_method_it_overrides():
    missing = []
    for name in semavoid.__all__:
        cls = getattr(semavoid, name)
        if not isinstance(cls, type):
            continue
        for attr, value in cls.__dict__.items():
            if attr.startswith("_") or not callable(value):
                continue
            if not (inspect.getdoc(getattr(cls, attr)) or "").strip():  # getdoc falls back to the overridden method
                missing.append(f"{name}.{attr}")
    assert not missing, f"public methods without a docstring: {missing}"


def test_entry_points_are_importable_as_functions():
    assert callable(semavoid.train) and callable(semavoid.evaluate)
    assert "Returns" in (semavoid.select_keypoints.__doc__ or "")  # shapes documented where tensors come back
