"""Velocity-command sampling (pure functions over batched tensors)."""

from __future__ import annotations

import torch


def uniform(low: float, high: float, shape: tuple[int, ...], generator: torch.Generator, device) -> torch.Tensor:
    return low + (high - low) * torch.rand(shape, generator=generator, device=device)


def sample_velocity_commands(
    num: int, ranges: tuple[tuple[float, float], ...], keep_prob: tuple[float, ...],
    generator: torch.Generator, device, standing_prob: float = 0.0,
) -> torch.Tensor:
    """Commands (num, 3) = (v_x m/s, v_y m/s, w_z rad/s): each component uniform in its range, then
    kept with its probability and otherwise set to zero; a whole command is zero with ``standing_prob``."""
    columns = []
    for (low, high), keep in zip(ranges, keep_prob):
        value = uniform(low, high, (num,), generator, device)
        kept = torch.rand((num,), generator=generator, device=device) < keep
        columns.append(value * kept)
    standing = torch.rand((num, 1), generator=generator, device=device) < standing_prob
    return torch.stack(columns, dim=1) * ~standing


def scale_range(bounds: tuple[float, float], fraction: float) -> tuple[float, float]:
    """The range ``bounds`` shrunk towards zero by ``fraction`` in [0, 1] (a command-range curriculum)."""
    return bounds[0] * fraction, bounds[1] * fraction


def next_range_fraction(fraction: float, tracking: float, cfg_step: float, threshold: float) -> float:
    """Grow a curriculum fraction by ``cfg_step`` (up to 1) when the mean normalised tracking reward of the
    episodes just ended, ``tracking`` in [0, 1], reaches ``threshold``."""
    return min(1.0, fraction + cfg_step) if tracking >= threshold else fraction
