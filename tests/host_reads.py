"""Counting the operations that read a device value back to the host (each a sync on CUDA), on any device."""

from __future__ import annotations

import collections

import torch
from torch.utils._python_dispatch import TorchDispatchMode


class ScalarReads(TorchDispatchMode):
    """Counts the operations that read a device value back to the host (a sync on CUDA)."""

    READS = ("aten.nonzero.default", "aten._local_scalar_dense.default", "aten.is_nonzero.default")

    def __init__(self):
        super().__init__()
        self.counts = collections.Counter()

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        boolean_index = str(func).startswith("aten.index.Tensor") and any(
            i is not None and i.dtype == torch.bool for i in args[1])
        if str(func) in self.READS or boolean_index:
            self.counts[str(func)] += 1
        return func(*args, **(kwargs or {}))
