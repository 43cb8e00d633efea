"""Import torchvision even when its compiled ops do not load, so that semavoid (and lightning) still import.

PyPI's torchvision wheels are built against CUDA torch. Next to a CPU torch their ``_C`` extension fails to load;
torchvision then still registers fake kernels for ``nms`` and ``qnms``, ops that only ``_C`` defines, and its import
dies with "operator torchvision::nms does not exist". torchmetrics imports torchvision whenever it is installed, so
``import lightning`` dies with it. :func:`guard_import` (run when this module is imported, first thing in
``import semavoid``) defines the two schemas, without kernels, and imports again: everything that does not need
torchvision's compiled ops works, and an op that does raises torchvision's own "Couldn't load custom C++ ops".
A process that imports lightning before semavoid (DDP's spawned workers) is not helped: install the matching build.
"""

from __future__ import annotations

import importlib.util
import sys

__all__ = ["guard_import", "compiled_ops_missing"]

_MISMATCH = "torchvision::nms does not exist"
_state = {"guarded": False}


def compiled_ops_missing() -> bool:
    """True when torchvision is imported but its compiled ops (NMS, RoI align...) are not available."""
    tv = sys.modules.get("torchvision")
    return tv is not None and not tv.extension._has_ops()


def guard_import() -> None:
    """Import an installed torchvision now, defining the two missing op schemas if its import needs them."""
    if _state["guarded"] or "torchvision" in sys.modules or importlib.util.find_spec("torchvision") is None:
        return
    _state["guarded"] = True
    try:
        import torchvision  # noqa: F401
    except RuntimeError as exc:
        if _MISMATCH not in str(exc):
            raise
        import torch

        lib = torch.library.Library("torchvision", "FRAGMENT")
        for op in ("nms", "qnms"):
            lib.define(f"{op}(Tensor dets, Tensor scores, float iou_threshold) -> Tensor")
        _state["library"] = lib  # the schemas live as long as the Library object
        for mod in [m for m in sys.modules if m == "torchvision" or m.startswith("torchvision.")]:
            del sys.modules[mod]  # the failed import left half-initialised modules behind
        import torchvision  # noqa: F401, F811


guard_import()
