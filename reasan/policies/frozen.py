"""A trained lower module running inside an upper module's env (the shield over loco, nav over both).

The upper policy's velocity command is clamped to the range the locomotion policy was trained for
before it enters the loco observation (which scales it by (2, 2, 0.25)); the lower policy keeps one
LSTM state per world, zeroed when that world resets.
"""

from __future__ import annotations

from pathlib import Path

import torch

from reasan.deploy.model_check import check_model
from reasan.deploy.policy import Policy
from reasan.interface import LOCO_COMMAND_HIGH, LOCO_COMMAND_LOW
from reasan.policies.runners import load_policy


def clamp_loco_command(command: torch.Tensor) -> torch.Tensor:
    """(N, 3) upper-module output -> the command the loco receives, inside [LOCO_COMMAND_LOW, LOCO_COMMAND_HIGH]."""
    low = torch.tensor(LOCO_COMMAND_LOW, device=command.device, dtype=command.dtype)
    high = torch.tensor(LOCO_COMMAND_HIGH, device=command.device, dtype=command.dtype)
    return torch.maximum(torch.minimum(command, high), low)


def load_frozen(path: Path, family: str, num_envs: int, device: str | torch.device = "cpu",
                slot: str | None = None) -> Policy:
    """The lower module at ``path`` for ``num_envs`` worlds, first checked to be a ``family`` model that fits this
    version's interface (reasan.deploy.model_check; ``slot`` names where it is plugged in, for the error)."""
    file = check_model(path, family, slot or f"a frozen {family} module")
    return load_policy(file, batch=num_envs, device=device)
