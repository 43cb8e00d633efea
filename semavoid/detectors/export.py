"""Exporting a trained detector: a plain state dict in the base detector's own key layout (``.pth`` and
``.safetensors``, with the architecture beside it) and an ONNX graph checked against PyTorch with onnxruntime."""

from __future__ import annotations

import json
import logging
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from ..errors import DataError
from ..io.weights import SPEC_KEY, spec_sidecar
from ..utils import require
from .base import Detector
from .weights import weights_module

log = logging.getLogger("semavoid")

__all__ = ["export_state_dict", "export_onnx", "OnnxLogits"]


def export_state_dict(detector: Detector, spec: Mapping[str, Any], out: str | Path) -> list[Path]:
    """Write ``<out>.pth``, ``<out>.safetensors`` and ``<out>.json`` (the spec without weights).

    The tensors are the state dict of the detector's weights module (for DeDoDe-L: kornia's ``DeDoDeDetector``, so
    ``kornia.feature.DeDoDe().detector.load_state_dict`` takes the file strictly).
    """
    from safetensors.torch import save_file

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().contiguous() for k, v in weights_module(detector).state_dict().items()}
    spec_json = json.dumps({k: v for k, v in dict(spec).items() if k != "weights"})
    pth, st = out.with_suffix(".pth"), out.with_suffix(".safetensors")
    torch.save(state, pth)
    save_file(state, str(st), metadata={SPEC_KEY: spec_json})
    spec_sidecar(pth).write_text(spec_json + "\n")
    return [pth, st, spec_sidecar(pth)]


class OnnxLogits(nn.Module):
    """What the ONNX graph computes: normalisation + the network's logits, for inputs whose height and width are
    multiples of the detector's ``size_multiple`` (14 for DeDoDe-L, as kornia pads). Pad before with the mean colour
    of the normalisation, which it turns into the zero pad :meth:`Detector.forward` adds, and crop after; the graph
    cannot trace the padding."""

    def __init__(self, detector: Detector):
        super().__init__()
        self.detector = detector

    def forward(self, images: Tensor) -> Tensor:
        x = images
        if self.detector._mean is not None:
            x = (x - self.detector._mean) / self.detector._std
        return self.detector.logits(x).float()


def export_onnx(detector: Detector, out: str | Path, sample_hw: tuple[int, int] = (64, 96)) -> dict[str, Any]:
    """Export ``detector`` to ``<out>.onnx`` (dynamic batch, height, width) and compare onnxruntime with PyTorch.

    Returns:
        ``{"path", "max_abs_diff", "checked_shapes"}``; the parity is measured at ``sample_hw`` and at a second,
        larger size (both multiples of ``size_multiple``), batch 1 and 2.
    """
    require("onnx", "ONNX export")  # torch.onnx writes through it
    ort = require("onnxruntime", "ONNX export")
    m = detector.size_multiple
    h, w = (max(m, (s // m) * m) for s in sample_hw)
    wrapper = OnnxLogits(detector.eval()).eval()
    path = Path(out).with_suffix(".onnx")
    path.parent.mkdir(parents=True, exist_ok=True)
    axes = {0: "batch", 2: "height", 3: "width"}
    try:
        _export(wrapper, path, h, w, axes)
        session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    except Exception as exc:  # an operator the exporter or onnxruntime does not support
        raise DataError(
            f"ONNX export is not possible for {type(detector).__name__}: {str(exc).splitlines()[0][:300]}; "
            "the .pth/.safetensors files are written (use onnx=false to skip ONNX)"
        ) from None
    worst, shapes = 0.0, []
    for b, (hh, ww) in ((1, (h, w)), (2, (h + 2 * m, w + m))):
        x = torch.rand(b, 3, hh, ww)
        with torch.no_grad():
            ref = detector(x).numpy()  # the detector's own forward, not the wrapper: any drift shows here
        got = session.run(None, {"images": x.numpy()})[0]
        worst = max(worst, float(np.abs(got - ref).max()))
        shapes.append([b, 3, hh, ww])
    log.info("ONNX %s: max |onnxruntime - torch| = %.3g on %s", path, worst, shapes)
    return {"path": str(path), "max_abs_diff": worst, "checked_shapes": shapes}


def _export(wrapper: nn.Module, path: Path, h: int, w: int, axes: dict[int, str]) -> None:
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the exporter's deprecation and tracer notes say nothing about this graph
        torch.onnx.export(
            wrapper,
            (torch.rand(1, 3, h, w),),
            str(path),
            input_names=["images"],
            output_names=["logits"],
            dynamic_axes={"images": axes, "logits": axes},
            opset_version=17,
            dynamo=False,  # the TorchScript exporter needs no extra package and handles these convolutional nets
        )
