"""A TrajectoryStorage holding a random rollout, for the storage, PPO and recurrent-model tests."""

from __future__ import annotations

import torch
from tensordict import TensorDict

from reasan.train.storage import TrajectoryStorage

STEPS, ENVS, ACTIONS, HIDDEN = 6, 7, 3, 5


def filled_storage(hidden_states: int, seed: int = 0) -> TrajectoryStorage:
    """A storage holding a random rollout with episodes ending at random steps; ``hidden_states``: 2 for an LSTM's
    (h, c), 1 for a GRU."""
    g = torch.Generator().manual_seed(seed)
    obs = TensorDict({"proprio": torch.zeros(ENVS, 4), "rays": torch.zeros(ENVS, 9)}, batch_size=[ENVS])
    s = TrajectoryStorage("rl", ENVS, STEPS, obs, [ACTIONS])
    for key, value in s.observations.items():
        value.copy_(torch.randn(value.shape, generator=g))
    s.dones.copy_((torch.rand(s.dones.shape, generator=g) < 0.3).byte())
    for name in ("actions", "values", "advantages", "returns", "actions_log_prob"):
        getattr(s, name).copy_(torch.randn(getattr(s, name).shape, generator=g))
    s.distribution_params = (torch.randn(STEPS, ENVS, ACTIONS, generator=g), torch.rand(STEPS, ENVS, ACTIONS, generator=g))
    s.saved_hidden_state_a = [torch.randn(STEPS, 1, ENVS, HIDDEN, generator=g) for _ in range(hidden_states)]
    s.saved_hidden_state_c = [torch.randn(STEPS, 1, ENVS, HIDDEN, generator=g) for _ in range(hidden_states)]
    return s
