"""``semavoid-export checkpoint=PATH out=PATH [onnx=false]``: a trained student as plain weights and ONNX."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import hydra
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig

from ..detectors.export import export_onnx, export_state_dict
from ..detectors.loading import load_detector
from ..errors import SemavoidError
from ..io.weights import read_weight_file
from ..utils import require
from .common import ensure_writable, options, report_and_exit, run_app

__all__ = ["ExportConfig", "export", "main"]

PROG = "semavoid-export"


@dataclass
class ExportConfig:
    """Options of ``semavoid-export`` (the schema of ``conf/export.yaml``).

    Attributes:
        checkpoint: a DistillationModule checkpoint, an exported student (``.pth``/``.safetensors``) or a weight name.
        out: output path without suffix; ``.pth``, ``.safetensors``, ``.json`` (and ``.onnx``) are written.
        onnx: also export ONNX and check it with onnxruntime.
        detector: the architecture when the file does not say: a name (``dedode_l``), a detector config
            (``{name: tiny_cnn, width: 8}``) or the same as a JSON string.
        height, width: the ONNX parity-check size (rounded to the detector's stride).
    """

    checkpoint: str = "???"
    out: str = "???"
    onnx: bool = True
    detector: Any = None
    height: int = 64
    width: int = 96


ConfigStore.instance().store(name="export_schema", node=ExportConfig)


def _architecture(detector: Any) -> dict[str, Any] | None:
    if detector is None or isinstance(detector, dict):
        return detector
    text = str(detector)
    return json.loads(text) if text.lstrip().startswith("{") else {"name": text}


def export(conf: ExportConfig) -> dict[str, Any]:
    """Run the export; return what was written (and the ONNX parity)."""
    if conf.onnx:  # before writing anything
        for module in ("onnx", "onnxruntime"):
            require(module, "onnx=true (onnx=false writes the weights only)")
    arch = _architecture(conf.detector)
    det = load_detector(conf.checkpoint, detector=arch)
    path = Path(conf.checkpoint)
    # the architecture the detector was built from: the override, else what the file says, else its class
    spec = arch or (read_weight_file(path)[1] if path.is_file() else None) or {"name": _registered_name(det)}
    ensure_writable(Path(conf.out).parent)
    spec = {k: v for k, v in dict(spec).items() if k != "weights"}
    report: dict[str, Any] = {"files": [str(p) for p in export_state_dict(det, spec, conf.out)], "spec": spec}
    if conf.onnx:
        report["onnx"] = export_onnx(det, conf.out, (conf.height, conf.width))
    return report


def _registered_name(det: Any) -> str:
    from ..detectors.registry import DETECTORS

    return next(name for name, cls in DETECTORS.items() if type(det) is cls)


@hydra.main(version_base="1.3", config_path="../conf", config_name="export")
def _hydra_main(cfg: DictConfig) -> None:
    try:
        conf = options(cfg, ExportConfig, "semavoid-export checkpoint=last.ckpt out=student")
        print(json.dumps(export(conf), indent=2))
    except SemavoidError as exc:
        report_and_exit(PROG, exc)


def main() -> None:
    """Console-script entry point."""
    run_app(PROG, _hydra_main)


if __name__ == "__main__":
    main()
