"""The safety expert as rsl-rl teacher and as a benchmark row: one packed privileged observation group.

The group "expert" (built by the shield task when ``env.expert_obs`` is on) holds, per world, the input command,
the base velocity in the yaw frame, the robot's response time constant and the nearest obstacles' constraints
(reasan.experts.safety.Constraints), so that the teacher is a parameter-free function of the observation.
"""

from __future__ import annotations

import dataclasses
import math

import torch
import torch.nn as nn

from reasan.deploy.policy import Policy
from reasan.experts import predictive
from reasan.experts.predictive import PredictiveExpertCfg, predictive_command
from reasan.experts.safety import Constraints, SafetyExpertCfg, check_cfg, safe_command
from reasan.interface import NUM_RAYS

EXPERT_GROUP = "expert"
CLEAN_RAYS_GROUP = "expert_rays"
"""The shield's rays without their training noise (a teacher's view: the noise makes range rates meaningless)."""
HEAD_DIM = 7
"""command (3), base velocity v_x, v_y, w_z in the yaw frame (3), response time constant s (1)."""
PER_OBSTACLE = 7
"""normal (2), distance m (1), velocity m/s (2), moving (1), radius m (1)."""
FAR_M = 1e3
"""Distance written for an empty slot (the observation must be finite)."""


def pack(command: torch.Tensor, vel_b: torch.Tensor, lag_s: torch.Tensor, cons: Constraints) -> torch.Tensor:
    """(N, HEAD_DIM + PER_OBSTACLE * M) from command (N, 3), vel_b (N, 3), lag_s (N,) and M constraints."""
    dist = torch.nan_to_num(cons.distance_m, posinf=FAR_M).clamp(max=FAR_M)
    per = torch.cat([cons.normal_b, dist[..., None], cons.velocity_b, cons.dynamic[..., None].float(),
                     cons.radius_m[..., None]], dim=-1)
    return torch.cat([command, vel_b, lag_s[:, None], per.flatten(1)], dim=1)


def unpack(obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, Constraints]:
    """The inverse of pack: command, vel_b, lag_s, constraints (FAR_M distances back to +inf)."""
    per = obs[:, HEAD_DIM:].reshape(obs.shape[0], -1, PER_OBSTACLE)
    dist = torch.where(per[..., 2] >= FAR_M, torch.full_like(per[..., 2], math.inf), per[..., 2])
    cons = Constraints(normal_b=per[..., 0:2], distance_m=dist, velocity_b=per[..., 3:5], dynamic=per[..., 5] > 0.5,
                       radius_m=per[..., 6])
    return obs[:, 0:3], obs[:, 3:6], obs[:, 6], cons


class ExpertTeacher(nn.Module):
    """Base of the rsl-rl teacher models (Distillation's ``teacher`` class): a parameter-free function of the
    observation groups ``groups`` (the privileged "expert" group unless a subclass reads others). Built as rsl-rl
    builds models, ``(obs, obs_groups, obs_set, output_dim, **cfg)`` with cfg the fields of ``cfg_type``, checked by
    ``check``."""

    is_recurrent = False
    name = "expert"
    groups: tuple[str, ...] = (EXPERT_GROUP,)

    def __init__(self, obs, obs_groups: dict[str, list[str]], obs_set: str, output_dim: int, **cfg):
        super().__init__()
        if tuple(obs_groups[obs_set]) != self.groups:
            raise ValueError(f"the {self.name} reads the observation groups {list(self.groups)}, got "
                             f"{obs_groups[obs_set]} (set env.expert_obs=true for the privileged group)")
        if output_dim != 3:
            raise ValueError(f"the {self.name} outputs 3 command components, not {output_dim}")
        self.cfg = self.cfg_type(**cfg)
        self.check(self.cfg)

    def reset(self, dones=None, hidden_state=None) -> None:
        """Stateless."""

    def get_hidden_state(self):
        return None

    def detach_hidden_state(self, dones=None) -> None:
        """Stateless."""


class SafetyExpertModel(ExpertTeacher):
    """The safety filter over the shield task's "expert" group."""

    name = "safety expert"
    cfg_type = SafetyExpertCfg
    check = staticmethod(check_cfg)

    def forward(self, obs, masks=None, hidden_state=None, stochastic_output: bool = False) -> torch.Tensor:
        command, vel_b, lag_s, cons = unpack(obs[EXPERT_GROUP])
        return safe_command(command, vel_b, cons, self.cfg, lag_s=lag_s)


class RayFilterTeacher(ExpertTeacher):
    """Base of the teachers that are shields over the rays: they read what the student reads, the shield's proprio
    group and its rays, but those without the training noise (``CLEAN_RAYS_GROUP``: range rates of noisy rays would
    make every hit a fast mover), so every label is nearly a function of the student's own observations. Stateful:
    rsl-rl resets them where episodes end. A subclass builds ``self.shield`` in ``make_shield(batch, device)``."""

    groups = ("proprio", CLEAN_RAYS_GROUP)

    def __init__(self, obs, obs_groups: dict[str, list[str]], obs_set: str, output_dim: int, **cfg):
        super().__init__(obs, obs_groups, obs_set, output_dim, **cfg)
        rays = obs[CLEAN_RAYS_GROUP]
        self.shield = self.make_shield(rays.shape[0], rays.device)

    def reset(self, dones=None, hidden_state=None) -> None:
        if dones is not None:
            self.shield.reset(dones.bool())

    def forward(self, obs, masks=None, hidden_state=None, stochastic_output: bool = False) -> torch.Tensor:
        return self.shield.act(obs["proprio"], obs[CLEAN_RAYS_GROUP])


class RayCbfExpertModel(RayFilterTeacher):
    """The barrier filter over the rays (reasan.experts.ray_cbf) as teacher. Its sectors give the constraints
    (num_constraints is ignored)."""

    name = "ray CBF expert"
    cfg_type = SafetyExpertCfg
    check = staticmethod(check_cfg)

    def make_shield(self, batch: int, device):
        from reasan.experts.ray_cbf import RayCbfCfg, RayCbfShield

        sectors = RayCbfCfg().sectors
        expert = dataclasses.replace(self.cfg, num_constraints=sectors)
        return RayCbfShield(batch, RayCbfCfg(expert=expert, sectors=sectors), device=device)


class PredictiveExpertModel(ExpertTeacher):
    """The predictive filter (reasan.experts.predictive) over the shield task's "expert" group."""

    name = "predictive expert"
    cfg_type = PredictiveExpertCfg
    check = staticmethod(predictive.check_cfg)

    def forward(self, obs, masks=None, hidden_state=None, stochastic_output: bool = False) -> torch.Tensor:
        command, vel_b, lag_s, cons = unpack(obs[EXPERT_GROUP])
        return predictive_command(command, vel_b, cons, self.cfg, lag_s=lag_s)


class RayPredictiveExpertModel(RayFilterTeacher):
    """The predictive filter over the rays (reasan.experts.ray_predictive) as teacher."""

    name = "ray predictive expert"
    cfg_type = PredictiveExpertCfg
    check = staticmethod(predictive.check_cfg)

    def make_shield(self, batch: int, device):
        from reasan.experts.ray_predictive import RayPredictiveCfg, RayPredictiveShield

        return RayPredictiveShield(batch, RayPredictiveCfg(predictive=self.cfg), device=device)


class PrivilegedShield(Policy):
    """The barrier expert as a shield row of the benchmark: reads its env's ground truth (``bind(env)`` per
    scenario); ``solve(command, vel_b, constraints, lag_s)`` is where a subclass puts another expert."""

    family = "shield"
    num_actions = 3
    metadata: dict = {}

    def __init__(self, batch: int, cfg: SafetyExpertCfg | None = None):
        from reasan.tasks.shield import PROPRIO_DIM

        self.batch, self.cfg = batch, cfg or SafetyExpertCfg()
        check_cfg(self.cfg)
        self.input_dims = {"proprio": PROPRIO_DIM, "rays": NUM_RAYS}
        self.obs_dim = PROPRIO_DIM + NUM_RAYS
        self.env = None

    def bind(self, env) -> None:
        self.env = env

    def reset(self, mask=None) -> None:
        """Stateless."""

    def solve(self, command: torch.Tensor, vel_b: torch.Tensor, cons: Constraints, lag_s: torch.Tensor) -> torch.Tensor:
        return safe_command(command, vel_b, cons, self.cfg, lag_s=lag_s)

    def act(self, proprio: torch.Tensor, rays: torch.Tensor) -> torch.Tensor:
        self.check_inputs((proprio, rays))
        if self.env is None:
            raise RuntimeError(f"{type(self).__name__}.act before bind(env)")
        command, vel_b, lag_s, cons = unpack(self.env.expert_observation())
        return self.solve(proprio[:, 6:9].to(command), vel_b, cons, lag_s)


class PrivilegedPredictiveShield(PrivilegedShield):
    """The predictive expert (reasan.experts.predictive) as a shield row of the benchmark."""

    def __init__(self, batch: int, cfg: PredictiveExpertCfg | None = None):
        super().__init__(batch)
        self.predictive_cfg = cfg or PredictiveExpertCfg()
        predictive.check_cfg(self.predictive_cfg)

    def solve(self, command: torch.Tensor, vel_b: torch.Tensor, cons: Constraints, lag_s: torch.Tensor) -> torch.Tensor:
        return predictive_command(command, vel_b, cons, self.predictive_cfg, lag_s=lag_s)
