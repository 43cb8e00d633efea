"""The public API: every name of ``semavoid.__all__`` resolves lazily to the object of the module it is declared in,
is documented and typed, and ``import semavoid`` stays light."""

from __future__ import annotations

import ast
import importlib
import inspect
import subprocess
import sys
from pathlib import Path

import pytest

import semavoid
from semavoid.errors import ConfigError
from tests.conftest import compose_config, compose_eval

INIT = Path(semavoid.__file__)
HEAVY = ("torch", "numpy", "lightning", "kornia", "cv2", "hydra", "omegaconf", "matplotlib", "h5py")


def _own_doc(obj) -> str:
    return (obj.__dict__.get("__doc__") if isinstance(obj, type) else obj.__doc__) or ""


def _public_functions():
    """``(qualified name, function)`` of every public function and of every public method (and ``__init__``) that a
    public class defines itself."""
    for name in semavoid.__all__:
        obj = getattr(semavoid, name)
        if isinstance(obj, type):
            for attr, value in obj.__dict__.items():
                if (attr == "__init__" or not attr.startswith("_")) and inspect.isfunction(value):
                    yield f"{name}.{attr}", value
        elif inspect.isfunction(obj):
            yield name, obj


def test_every_public_name_is_the_object_of_its_declared_module():
    assert semavoid.__all__ == sorted(semavoid._EXPORTS) and set(semavoid.__all__) <= set(dir(semavoid))
    for name, module in semavoid._EXPORTS.items():
        declared = importlib.import_module(module, "semavoid")
        assert getattr(semavoid, name) is getattr(declared, name), name
        assert getattr(semavoid, name).__module__.startswith(declared.__name__), name
    with pytest.raises(AttributeError, match="no attribute 'DeDoDe'"):
        semavoid.DeDoDe  # noqa: B018


def test_the_type_checking_imports_list_the_same_names_from_the_same_modules():
    tree = ast.parse(INIT.read_text())
    block = next(n for n in tree.body if isinstance(n, ast.If) and ast.unparse(n.test) == "TYPE_CHECKING")
    imported = {
        a.name: "." + (n.module or "") for n in ast.walk(block) if isinstance(n, ast.ImportFrom) for a in n.names
    }
    assert imported == semavoid._EXPORTS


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


def test_every_public_function_and_method_is_typed():
    untyped = []
    for qual, fn in _public_functions():
        sig = inspect.signature(fn)
        untyped += [f"{qual}({p.name})" for p in sig.parameters.values()
                    if p.name not in ("self", "cls") and p.annotation is inspect.Parameter.empty]  # fmt: skip
        if sig.return_annotation is inspect.Signature.empty and not qual.endswith(".__init__"):
            untyped.append(f"{qual} -> ?")
    assert not untyped, f"public functions without annotations: {untyped}"


def test_functions_returning_tensors_document_their_shapes():
    for name in ("select_keypoints", "masked_distillation_kl", "load_detector", "on_mask_fraction", "kept_fraction"):
        doc = getattr(semavoid, name).__doc__ or ""
        assert "Returns" in doc or "Example" in doc, name
        assert "(B," in doc, f"{name}: no tensor shape in its docstring"


def test_the_entry_points_take_a_composed_config_and_check_it_before_any_work(tmp_path):
    for fn in (semavoid.train, semavoid.evaluate):
        sig = inspect.signature(fn)
        assert list(sig.parameters) == ["cfg"] and str(sig.return_annotation) == "dict[str, Any]"
    with pytest.raises(ConfigError, match="preserve_weight"):
        semavoid.train(compose_config(["loss.preserve_weight=-1"], str(tmp_path / "train")))
    with pytest.raises(ConfigError, match=r"choose a benchmark: \+benchmark="):
        semavoid.evaluate(compose_eval([], str(tmp_path / "eval")))
    assert not (tmp_path / "train").exists() and not (tmp_path / "eval").exists()  # refused before writing


def _loaded_after(code: str) -> list[str]:
    """The heavy packages in ``sys.modules`` after ``code`` runs in a fresh interpreter."""
    probe = f"import sys\n{code}\nprint(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
    res = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return res.stdout.split()


def test_import_semavoid_is_light():
    assert _loaded_after("import semavoid; semavoid.__version__") == []
    # the loss and the keypoint selection need torch and numpy, not the training or vision stacks
    assert _loaded_after("from semavoid import masked_distillation_kl, select_keypoints") == ["torch", "numpy"]
