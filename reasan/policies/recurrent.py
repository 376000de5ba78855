"""rsl-rl's recurrent model, unpadding update batches by precomputed rows instead of a boolean mask.

In a recurrent PPO update the LSTM runs over trajectories padded to the rollout length, and rsl-rl's
``unpad_trajectories`` selects the real steps with a boolean mask. On CUDA a boolean index is a host sync (its size is
read back), once in the forward pass and once more in the backward pass, for the actor and for the critic in every
mini-batch: 80 syncs per loco update. The rows of the real steps depend only on the rollout's done flags, so
``reasan.train.storage.TrajectoryStorage`` computes them once per update and hands them over with the masks."""

from __future__ import annotations

import torch
from rsl_rl.models import RNNModel
from rsl_rl.modules import RNN, HiddenState
from rsl_rl.utils import unpad_trajectories


class TrajectoryMasks(torch.Tensor):
    """Padded-trajectory masks (T, trajectories), bool, that also carry ``valid_rows``: (T * envs,) long, the rows of
    the real steps in the trajectory-major flattening (trajectories * T) of a padded batch, env-major, as rsl-rl's
    ``unpad_trajectories`` orders them. Operations on it return plain tensors."""

    __torch_function__ = torch._C._disabled_torch_function_impl
    valid_rows: torch.Tensor

    @staticmethod
    def of(masks: torch.Tensor, valid_rows: torch.Tensor) -> TrajectoryMasks:
        tagged = masks.as_subclass(TrajectoryMasks)
        tagged.valid_rows = valid_rows
        return tagged


def unpad(padded: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
    """(T, trajectories, ...) padded outputs -> (T, envs, ...) real steps: rsl-rl's ``unpad_trajectories``, without a
    host sync when ``masks`` is a TrajectoryMasks."""
    if not isinstance(masks, TrajectoryMasks):
        return unpad_trajectories(padded, masks)
    steps, rest = padded.shape[0], padded.shape[2:]
    rows = padded.transpose(0, 1).reshape(-1, *rest).index_select(0, masks.valid_rows)
    return rows.view(-1, steps, *rest).transpose(0, 1)


class TrajectoryRNN(RNN):
    """rsl-rl's RNN (same parameters and state dict) whose batch mode unpads with ``unpad``."""

    def forward(self, input: torch.Tensor, masks: torch.Tensor | None = None,
                hidden_state: HiddenState = None) -> torch.Tensor:
        if masks is None:
            return super().forward(input, masks, hidden_state)
        if hidden_state is None:
            raise ValueError("Hidden states not passed to RNN module during policy update")
        out, _ = self.rnn(input, hidden_state)
        return unpad(out, masks)


class TrajectoryRNNModel(RNNModel):
    """rsl-rl's RNNModel with a TrajectoryRNN: the same parameters, state dict and exported graphs."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        old = self.rnn.rnn
        with torch.random.fork_rng(devices=[]):  # the seed's stream stays rsl-rl's: later modules initialise alike
            self.rnn = TrajectoryRNN(old.input_size, old.hidden_size, old.num_layers,
                                     "gru" if isinstance(old, torch.nn.GRU) else "lstm")
        self.rnn.rnn.load_state_dict(old.state_dict())
