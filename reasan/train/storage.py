"""rsl-rl's rollout storage with recurrent mini-batches laid out once per update instead of once per mini-batch.

rsl-rl's ``recurrent_mini_batch_generator`` counts each mini-batch's trajectories and gathers their initial hidden
states with boolean masks, again in every epoch: on CUDA each count and mask is a host sync (about 320 per loco
update of 5 epochs x 4 mini-batches), and each sync drains the device queue. The layout depends only on the done
flags, which do not change during the update, so here one read of them gives every mini-batch's trajectory range as
Python ints and the hidden states at trajectory starts are gathered once. The masks come as
``reasan.policies.recurrent.TrajectoryMasks``, which also carry the rows of the real steps for the models to unpad by.
The batches are the same tensors as rsl-rl's (tests/train/test_storage.py compares them)."""

from __future__ import annotations

from collections.abc import Generator

import torch
from rsl_rl.storage import RolloutStorage
from rsl_rl.utils import split_and_pad_trajectories

from reasan.policies.recurrent import TrajectoryMasks


class TrajectoryStorage(RolloutStorage):
    """A drop-in RolloutStorage; only the recurrent generator differs."""

    @classmethod
    def like(cls, storage: RolloutStorage) -> TrajectoryStorage:
        """An empty storage with the same buffers as ``storage`` (which must hold no rollout yet)."""
        return cls(storage.training_type, storage.num_envs, storage.num_transitions_per_env, storage.observations[0],
                   storage.actions_shape, storage.device)

    def trajectory_starts(self) -> torch.Tensor:
        """(num_envs, num_steps) bool on the host: the steps that begin a trajectory (the first step, and every step
        after a done). One host read of the done flags."""
        dones = self.dones.squeeze(-1).to("cpu", torch.bool)
        starts = torch.ones_like(dones)
        starts[1:] = dones[:-1]
        return starts.transpose(0, 1)

    def recurrent_mini_batch_generator(self, num_mini_batches: int, num_epochs: int = 8
                                       ) -> Generator[RolloutStorage.Batch, None, None]:
        """Yield ``num_epochs`` x ``num_mini_batches`` batches of whole envs, as rsl-rl's generator does."""
        if self.training_type != "rl":
            raise ValueError("recurrent mini-batches are for reinforcement learning storage")
        if not 1 <= num_mini_batches <= self.num_envs:
            raise ValueError(f"num_mini_batches must be in [1, {self.num_envs}], got {num_mini_batches}")
        padded_obs, masks = split_and_pad_trajectories(self.observations, self.dones)
        starts = self.trajectory_starts()
        trajectories_so_far = [0] + starts.sum(dim=1).cumsum(0).tolist()  # index e: trajectories of envs before e
        env_bounds = [i * self.num_envs // num_mini_batches for i in range(num_mini_batches + 1)]
        traj_bounds = [trajectories_so_far[e] for e in env_bounds]
        # trajectories are numbered env-major, as split_and_pad_trajectories numbers them
        start_rows = starts.flatten().nonzero().squeeze(1).to(self.device)
        hidden_a = _rows(self.saved_hidden_state_a, start_rows)
        hidden_c = _rows(self.saved_hidden_state_c, start_rows)
        # every env has num_steps real steps: the mini-batch of envs [e0, e1) owns rows [e0 * T, e1 * T) of the real
        # steps in the trajectory-major flattening, offset by its first trajectory
        steps = self.num_transitions_per_env
        real_rows = masks.transpose(0, 1).flatten().nonzero().squeeze(1)
        batch_masks = [TrajectoryMasks.of(masks[:, traj_bounds[i]:traj_bounds[i + 1]],
                                          real_rows[env_bounds[i] * steps:env_bounds[i + 1] * steps]
                                          - traj_bounds[i] * steps) for i in range(num_mini_batches)]
        for _ in range(num_epochs):
            for i in range(num_mini_batches):
                envs = slice(env_bounds[i], env_bounds[i + 1])
                trajs = slice(traj_bounds[i], traj_bounds[i + 1])
                yield RolloutStorage.Batch(
                    observations=padded_obs[:, trajs],
                    actions=self.actions[:, envs],
                    values=self.values[:, envs],
                    advantages=self.advantages[:, envs],
                    returns=self.returns[:, envs],
                    old_actions_log_prob=self.actions_log_prob[:, envs],
                    old_distribution_params=tuple(p[:, envs] for p in self.distribution_params),
                    hidden_states=(_pick(hidden_a, trajs), _pick(hidden_c, trajs)),
                    masks=batch_masks[i],
                )


def _rows(saved: list[torch.Tensor] | None, rows: torch.Tensor) -> list[torch.Tensor] | None:
    """Saved hidden states [(steps, layers, envs, hidden)] -> [(trajectories, layers, hidden)] at the trajectory
    starts; ``rows`` index the env-major (envs * steps) flattening."""
    if saved is None:
        return None
    return [s.permute(2, 0, 1, 3).flatten(0, 1).index_select(0, rows) for s in saved]


def _pick(states: list[torch.Tensor] | None, trajs: slice):
    """One mini-batch's initial hidden states, (layers, trajectories, hidden): a tensor (GRU) or a tuple (LSTM)."""
    if states is None:
        return None
    picked = [s[trajs].transpose(0, 1).contiguous() for s in states]
    return picked[0] if len(picked) == 1 else tuple(picked)
