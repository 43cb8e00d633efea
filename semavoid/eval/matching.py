"""Brute-force mutual-nearest-neighbour matching (cross-check), the matcher of every benchmark in the paper."""

from __future__ import annotations

import numpy as np
import torch

from ..errors import ConfigError

__all__ = ["mutual_nn_match"]

_BLOCK = 4096


def _distances(d0: torch.Tensor, d1: torch.Tensor, metric: str) -> torch.Tensor:
    if metric == "l2":
        return torch.cdist(d0.T.float(), d1.T.float())
    if metric == "hamming":
        bits0 = np.unpackbits(d0.T.numpy().astype(np.uint8), axis=1).astype(np.float32)
        bits1 = np.unpackbits(d1.T.numpy().astype(np.uint8), axis=1).astype(np.float32)
        b0, b1 = torch.from_numpy(bits0), torch.from_numpy(bits1)
        # |a xor b| = |a| + |b| - 2 a.b for 0/1 vectors
        return b0.sum(1, keepdim=True) + b1.sum(1)[None] - 2 * b0 @ b1.T
    raise ValueError(f"metric must be 'l2' or 'hamming', got {metric!r}")


def mutual_nn_match(desc0: np.ndarray, desc1: np.ndarray, metric: str = "l2") -> np.ndarray:
    """Mutual nearest neighbours between two descriptor sets.

    Args:
        desc0: ``(D,N0)`` descriptors (float, or uint8 bytes for ``hamming``).
        desc1: ``(D,N1)``.
        metric: ``"l2"`` or ``"hamming"``.

    Returns:
        ``(M,2)`` int64 index pairs ``(i0, i1)``, each the other's nearest neighbour (ties to the lower index).
    """
    if desc0.ndim != 2 or desc1.ndim != 2 or desc0.shape[0] != desc1.shape[0]:
        raise ValueError(f"descriptors must be (D,N0) and (D,N1) with the same D, got {desc0.shape}, {desc1.shape}")
    if desc0.shape[0] == 0:
        raise ConfigError(
            "the feature method has no descriptor (D=0); matching benchmarks need one, e.g. "
            "features.descriptor='{name: sift}' or '{name: dedode, weights: B-upright}'"
        )
    if desc0.shape[1] == 0 or desc1.shape[1] == 0:
        return np.zeros((0, 2), np.int64)
    t0 = torch.from_numpy(np.ascontiguousarray(desc0))
    t1 = torch.from_numpy(np.ascontiguousarray(desc1))
    n0, n1 = desc0.shape[1], desc1.shape[1]
    nn01 = torch.empty(n0, dtype=torch.long)
    best10 = torch.full((n1,), float("inf"))
    nn10 = torch.zeros(n1, dtype=torch.long)
    # row blocks bound the memory of the distance matrix (20k x 20k floats would be 1.6 GB)
    for start in range(0, n0, _BLOCK):
        dist = _distances(t0[:, start : start + _BLOCK], t1, metric)
        nn01[start : start + len(dist)] = dist.argmin(1)
        val, idx = dist.min(0)
        better = val < best10
        best10[better], nn10[better] = val[better], idx[better] + start
    i0 = torch.arange(n0)
    mutual = nn10[nn01] == i0
    return torch.stack([i0[mutual], nn01[mutual]], 1).numpy().astype(np.int64)
