"""Velocity-command sampling (pure functions over batched tensors)."""

from __future__ import annotations

import torch


def uniform(low: float, high: float, shape: tuple[int, ...], generator: torch.Generator, device) -> torch.Tensor:
    return low + (high - low) * torch.rand(shape, generator=generator, device=device)


def sample_velocity_commands(
    num: int, ranges: tuple[tuple[float, float], ...], keep_prob: tuple[float, ...],
    generator: torch.Generator, device,
) -> torch.Tensor:
    """Commands (num, 3) = (v_x m/s, v_y m/s, w_z rad/s): each component uniform in its range, then
    kept with its probability and otherwise set to zero."""
    columns = []
    for (low, high), keep in zip(ranges, keep_prob):
        value = uniform(low, high, (num,), generator, device)
        kept = torch.rand((num,), generator=generator, device=device) < keep
        columns.append(value * kept)
    return torch.stack(columns, dim=1)
