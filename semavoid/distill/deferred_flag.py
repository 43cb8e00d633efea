"""A device flag whose host read is deferred: copied without blocking when staged, read once per optimizer step,
so reading it does not stall a GPU's queued work."""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["DeferredFlag"]


class DeferredFlag:
    """A device bool that the host reads later: copied without blocking when staged, so reading it waits only for
    the work queued before the copy (on a GPU the forward pass, while the backward pass still runs)."""

    _host: Tensor | None = None
    _event: torch.cuda.Event | None = None

    def stage(self, flag: Tensor) -> None:
        """Start copying ``flag`` (a 0-dim bool tensor) to the host."""
        if flag.is_cuda:
            self._host = torch.empty((), dtype=torch.bool, pin_memory=True)  # pinned, or the copy would block
            self._host.copy_(flag, non_blocking=True)
            self._event = torch.cuda.Event()
            self._event.record()
        else:  # nothing to overlap elsewhere: read it when asked
            self._host, self._event = flag, None

    def read(self) -> bool:
        """The staged flag (False if none), which is then cleared; the one host sync of an optimizer step."""
        if self._event is not None:
            self._event.synchronize()
        value = self._host is not None and bool(self._host)
        self._host, self._event = None, None  # nothing unpicklable left between steps (deepcopy, spawn)
        return value
