"""Brute-force mutual-nearest-neighbour matching (cross-check), the matcher of every benchmark in the paper."""

from __future__ import annotations

import numpy as np
import torch

from ...errors import ConfigError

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


def mutual_nn_match(desc0: np.ndarray, desc1: np.ndarray, metric: str = "l2", ratio: float | None = None) -> np.ndarray:
    """Mutual nearest neighbours between two descriptor sets, optionally with Lowe's ratio test.

    Args:
        desc0: ``(D,N0)`` descriptors (float, or uint8 bytes for ``hamming``).
        desc1: ``(D,N1)``.
        metric: ``"l2"`` or ``"hamming"``.
        ratio: None (the paper's plain cross-check), or keep a mutual pair only if, in both directions, its distance
            is at most ``ratio`` times the distance to the second-nearest neighbour (Lowe's test on distances, as
            hloc's ``NN-ratio`` and COLMAP's ``max_ratio``). Both directions: the matches of ``(b, a)`` are those
            of ``(a, b)`` swapped. Dense detectors put keypoints one or two pixels apart, whose descriptors are
            nearly equal: the test drops the pairs that could as well have been matched to a neighbour.

    Returns:
        ``(M,2)`` int64 index pairs ``(i0, i1)``, each the other's nearest neighbour (ties to the lower index).

    Example:
        >>> d0 = np.array([[0.0, 1.0]])
        >>> d1 = np.array([[0.1, 0.95, 1.045]])  # 1.0 lies almost as near 0.95 as 1.045: ambiguous
        >>> mutual_nn_match(d0, d1).tolist(), mutual_nn_match(d0, d1, ratio=0.8).tolist()
        ([[0, 0], [1, 2]], [[0, 0]])
    """
    if desc0.ndim != 2 or desc1.ndim != 2 or desc0.shape[0] != desc1.shape[0]:
        raise ValueError(f"descriptors must be (D,N0) and (D,N1) with the same D, got {desc0.shape}, {desc1.shape}")
    if ratio is not None and not 0 < ratio <= 1:
        raise ConfigError(f"the ratio test's ratio must be in (0, 1], got {ratio}")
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
    nn01, first01, second01 = (torch.empty(n0, dtype=torch.long), torch.empty(n0), torch.full((n0,), float("inf")))
    first10, second10 = torch.full((n1,), float("inf")), torch.full((n1,), float("inf"))
    nn10 = torch.zeros(n1, dtype=torch.long)
    # row blocks bound the memory of the distance matrix (20k x 20k floats would be 1.6 GB)
    for start in range(0, n0, _BLOCK):
        dist = _distances(t0[:, start : start + _BLOCK], t1, metric)
        rows = slice(start, start + len(dist))
        top = dist.topk(min(2, n1), dim=1, largest=False)
        nn01[rows], first01[rows] = top.indices[:, 0], top.values[:, 0]
        if n1 > 1:
            second01[rows] = top.values[:, 1]
        col = dist.topk(min(2, len(dist)), dim=0, largest=False)
        val, idx = col.values[0], col.indices[0]
        block_second = col.values[1] if len(dist) > 1 else torch.full_like(val, float("inf"))
        better = val < first10
        # the two smallest of {first, second} and this block's two smallest
        second10 = torch.minimum(torch.maximum(first10, val), torch.minimum(second10, block_second))
        first10[better], nn10[better] = val[better], idx[better] + start
    i0 = torch.arange(n0)
    keep = nn10[nn01] == i0
    if ratio is not None:
        j = nn01
        keep &= (first01 <= ratio * second01) & (first10[j] <= ratio * second10[j])
    return torch.stack([i0[keep], nn01[keep]], 1).numpy().astype(np.int64)
