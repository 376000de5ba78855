"""A trained lower module running inside an upper module's env (the shield over loco, nav over both).

The upper policy's velocity command is clamped to the range the locomotion policy was trained for
before it enters the loco observation (which scales it by (2, 2, 0.25)); the lower policy keeps one
LSTM state per world, zeroed when that world resets.
"""

from __future__ import annotations

from pathlib import Path

import torch

from reasan.deploy.policy import Policy
from reasan.policies.runners import load_policy
from reasan.errors import ReasanError
from reasan.interface import LOCO_COMMAND_LIMITS



def clamp_loco_command(command: torch.Tensor) -> torch.Tensor:
    """(N, 3) upper-module output -> a command inside LOCO_COMMAND_LIMITS."""
    limit = torch.tensor(LOCO_COMMAND_LIMITS, device=command.device, dtype=command.dtype)
    return torch.maximum(torch.minimum(command, limit), -limit)


def load_frozen(path: Path, family: str, num_envs: int, device: str | torch.device = "cpu") -> Policy:
    """The lower module at ``path`` for ``num_envs`` worlds; raises if it is of another task family."""
    policy = load_policy(path, batch=num_envs, device=device)
    if policy.family != family:
        raise ReasanError(f"{str(path)!r} is a {policy.family!r} policy; a {family!r} policy is needed here")
    return policy
