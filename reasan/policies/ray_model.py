"""Recurrent actor-critic with a circular 1-D CNN encoder for ray observations (shield and navigation).

Ray groups are flattened (channels x 180) vectors of ranges around the robot; each is encoded by a
circular CNN (the fan wraps around at +-180 deg) + MLP, concatenated with the other (proprioceptive)
groups and fed to the LSTM of rsl-rl's RNNModel (reasan.policies.recurrent). The release's actor: 1 ray channel
-> 64-d, LSTM 256, MLP 512-256-128; its critic: 3 channels (the three layers) -> 128-d.
"""

from __future__ import annotations

import copy

import torch
import torch.nn as nn
from tensordict import TensorDict

from reasan.interface import NUM_RAYS
from reasan.policies.recurrent import TrajectoryRNNModel


class CircularRayEncoder(nn.Module):
    """(..., channels * 180) -> (..., out_dim): three circular convs with ELU and max-pooling, then an MLP."""

    def __init__(self, in_channels: int, conv_channels=(4, 8, 16), kernels=(5, 3, 3), pools=(2, 2, 3),
                 mlp_dims=(256, 256), out_dim: int = 64, num_rays: int = NUM_RAYS):
        super().__init__()
        layers, length, channels = [], num_rays, in_channels
        for out_c, k, pool in zip(conv_channels, kernels, pools):
            layers += [nn.Conv1d(channels, out_c, k, padding=k // 2, padding_mode="circular"), nn.ELU(), nn.MaxPool1d(pool)]
            channels, length = out_c, length // pool
        self.conv = nn.Sequential(*layers)
        dims = [channels * length, *mlp_dims]
        mlp = []
        for a, b in zip(dims[:-1], dims[1:]):
            mlp += [nn.Linear(a, b), nn.ELU()]
        mlp.append(nn.Linear(dims[-1], out_dim))
        self.mlp = nn.Sequential(*mlp)
        self.in_channels, self.num_rays, self.out_dim = in_channels, num_rays, out_dim

    def forward(self, rays: torch.Tensor) -> torch.Tensor:
        lead = rays.shape[:-1]
        x = rays.reshape(-1, self.in_channels, self.num_rays)
        return self.mlp(self.conv(x).flatten(1)).reshape(*lead, self.out_dim)


class RayRNNModel(TrajectoryRNNModel):
    """rsl-rl's RNNModel (reasan.policies.recurrent's) whose observation groups named in ``ray_groups`` go through a
    CircularRayEncoder.

    ``ray_encoder`` holds the encoder's keyword arguments (conv_channels, mlp_dims, out_dim, ...); the
    channel count of each ray group is its size / 180.
    """

    def __init__(self, obs: TensorDict, obs_groups: dict[str, list[str]], obs_set: str, output_dim: int,
                 ray_groups: tuple[str, ...] = ("rays",), ray_encoder: dict | None = None, **kwargs):
        self._ray_groups = tuple(g for g in ray_groups if g in obs_groups[obs_set])
        self._ray_encoder_cfg = dict(ray_encoder or {})
        self._group_dims = {g: int(obs[g].shape[-1]) for g in obs_groups[obs_set]}
        super().__init__(obs, obs_groups, obs_set, output_dim, **kwargs)
        self.ray_encoders = nn.ModuleDict({
            g: CircularRayEncoder(obs[g].shape[-1] // NUM_RAYS, **self._ray_encoder_cfg) for g in self._ray_groups
        })

    def _get_obs_dim(self, obs: TensorDict, obs_groups: dict[str, list[str]], obs_set: str) -> tuple[list[str], int]:
        groups, _ = super()._get_obs_dim(obs, obs_groups, obs_set)
        out_dim = self._ray_encoder_cfg.get("out_dim", 64)
        dim = sum(out_dim if g in self._ray_groups else obs[g].shape[-1] for g in groups)
        for g in self._ray_groups:
            if obs[g].shape[-1] % NUM_RAYS:
                raise ValueError(f"ray group {g!r} has {obs[g].shape[-1]} values, not a multiple of {NUM_RAYS}")
        return groups, dim

    def encode(self, obs: TensorDict) -> torch.Tensor:
        """LSTM input: the non-ray groups, then each encoded ray group, (..., obs_dim)."""
        parts = [obs[g] for g in self.obs_groups if g not in self._ray_groups]
        parts += [self.ray_encoders[g](obs[g]) for g in self._ray_groups]
        return self.obs_normalizer(torch.cat(parts, dim=-1))

    def get_latent(self, obs: TensorDict, masks: torch.Tensor | None = None, hidden_state=None) -> torch.Tensor:
        return self.rnn(self.encode(obs), masks, hidden_state).squeeze(0)

    def update_normalization(self, obs: TensorDict) -> None:
        if self.obs_normalization:
            raise NotImplementedError("observation normalisation is not used with ray encoders")

    def as_onnx(self) -> nn.Module:
        return _OnnxRayRNN(self)


class _OnnxRayRNN(nn.Module):
    """Deterministic recurrent step for ONNX: (proprio_obs, ray_obs, h_in, c_in) -> (actions, h_out, c_out)."""

    is_recurrent = True
    input_names = ["proprio_obs", "ray_obs", "h_in", "c_in"]
    output_names = ["actions", "h_out", "c_out"]

    def __init__(self, model: RayRNNModel):
        super().__init__()
        if len(model._ray_groups) != 1:
            raise ValueError("ONNX export supports exactly one ray group")
        self.proprio_groups = [g for g in model.obs_groups if g not in model._ray_groups]
        self.ray_group = model._ray_groups[0]
        self.proprio_dim = sum(model._group_dims[g] for g in self.proprio_groups)
        self.ray_dim = model._group_dims[self.ray_group]
        self.encoder = copy.deepcopy(model.ray_encoders[self.ray_group])
        self.rnn = copy.deepcopy(model.rnn.rnn)
        self.mlp = copy.deepcopy(model.mlp)
        self.deterministic_output = model.distribution.as_deterministic_output_module()
        self.hidden_size, self.num_layers = self.rnn.hidden_size, self.rnn.num_layers

    def forward(self, proprio_obs, ray_obs, h_in, c_in):
        x = torch.cat([proprio_obs, self.encoder(ray_obs)], dim=-1)
        x, (h, c) = self.rnn(x.unsqueeze(0), (h_in, c_in))
        return self.deterministic_output(self.mlp(x.squeeze(0))), h, c

    def get_dummy_inputs(self):
        h = torch.zeros(self.num_layers, 1, self.hidden_size)
        return torch.zeros(1, self.proprio_dim), torch.zeros(1, self.ray_dim), h, h.clone()
