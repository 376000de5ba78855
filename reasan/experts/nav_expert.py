"""The map expert (reasan.experts.guidance) as rsl-rl teacher of the nav task and as the nav slot of a scenario.

The nav task's privileged group "expert" (``env.expert_obs``) holds, per world, the goal and the field's path
ahead in the yaw frame and the clearance, so that the teacher is a parameter-free function of the observation. In
the scenarios (``--modules expert``) the same expert reads the scenario's ground truth (the static obstacles'
guidance of reasan.experts.guidance_map) and drives the frozen shield and loco in place of the nav policy.
"""

from __future__ import annotations

import torch

from reasan.deploy.policy import Policy
from reasan.errors import ReasanError
from reasan.experts.guidance import GuidanceExpertCfg, check_cfg, follow_command, path_ahead
from reasan.experts.guidance_map import GuidanceMapCfg, layout_guidance
from reasan.experts.teacher import EXPERT_GROUP, ExpertTeacher
from reasan.interface import NUM_RAYS

HEAD_DIM = 3
"""goal (x, y) in the yaw frame, m (2); clearance, m (1); then the path points (x, y) in the yaw frame, m."""


def _to_yaw_frame(xy_w: torch.Tensor, yaw_rad: torch.Tensor) -> torch.Tensor:
    """(N, ..., 2) world-frame offsets rotated by -yaw (N,)."""
    c, s = torch.cos(yaw_rad), torch.sin(yaw_rad)
    c, s = c.reshape(-1, *[1] * (xy_w.ndim - 2)), s.reshape(-1, *[1] * (xy_w.ndim - 2))
    return torch.stack([c * xy_w[..., 0] + s * xy_w[..., 1], -s * xy_w[..., 0] + c * xy_w[..., 1]], dim=-1)


def pack(goal_b: torch.Tensor, clearance_m: torch.Tensor, path_b: torch.Tensor) -> torch.Tensor:
    """(N, HEAD_DIM + 2 P) from goal_b (N, 2), clearance_m (N,) and path_b (N, P, 2); a clearance beyond the
    obstacles (+inf) is written as 1 km (the observation must be finite)."""
    return torch.cat([goal_b, clearance_m.clamp(max=1e3)[:, None], path_b.flatten(1)], dim=1)


def unpack(obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The inverse of pack: goal_b, clearance_m, path_b."""
    return obs[:, 0:2], obs[:, 2], obs[:, HEAD_DIM:].reshape(obs.shape[0], -1, 2)


class GuidanceExpertModel(ExpertTeacher):
    """The map expert over the nav task's "expert" group (reasan.experts.teacher.ExpertTeacher)."""

    name = "guidance expert"
    cfg_type = GuidanceExpertCfg
    check = staticmethod(check_cfg)

    def forward(self, obs, masks=None, hidden_state=None, stochastic_output: bool = False) -> torch.Tensor:
        goal_b, clearance_m, path_b = unpack(obs[EXPERT_GROUP])
        return follow_command(path_b, goal_b, clearance_m, self.cfg)


def nav_expert_observation(env) -> torch.Tensor:
    """(N, HEAD_DIM + 2 x env.cfg.expert_path_points) the "expert" group of a NavEnv: its bank's guidance path
    ahead (the straight line where the goal was set by hand), the goal and the clearance to every obstacle."""
    b, num = env.body, env.cfg.expert_path_points
    pos, spawn = b.base_pos_w[:, :2], env.spawn_xy
    path_w = env.goal_w[:, None, :].expand(-1, num, -1).clone()
    for ids, bank in zip(env.type_ids, env.banks):  # banks live in their layout frame: world = layout - spawn
        if ids.numel():
            path_w[ids] = path_ahead(bank.guidance, env.entry[ids], pos[ids] + spawn[ids], env.goal_w[ids] + spawn[ids],
                                     num) - spawn[ids, None, :]
    path_w = torch.where(env.guidance_on[:, None, None], path_w, env.goal_w[:, None, :])
    clearance = env.layout.footprint_gaps(pos).amin(dim=1)
    return pack(env.goal_b(), clearance, _to_yaw_frame(path_w - pos[:, None, :], b.base_yaw_rad))


class MapExpertNav(Policy):
    """The nav slot of a scenario's "expert (map)" system: the expert over the guidance of each world's static
    obstacles towards its goals (multirobot: both ends), reading the worlds' robot poses and clearance."""

    family = "nav"
    num_actions = 3
    metadata: dict = {}

    def __init__(self, worlds, cfg: GuidanceExpertCfg | None = None, map_cfg: GuidanceMapCfg | None = None,
                 path_points: int = 12):
        from reasan.tasks.nav import PROPRIO_DIM

        self.cfg, self.path_points = cfg or GuidanceExpertCfg(), path_points
        check_cfg(self.cfg)
        self.input_dims = {"proprio": PROPRIO_DIM, "rays": NUM_RAYS}
        self.obs_dim = PROPRIO_DIM + NUM_RAYS
        self.worlds, self.batch = worlds, worlds.num_envs
        sc = worlds.scene
        self.targets_w = sc.ends_w if sc.num_robot_slots else sc.goal_w[:, None, :]
        self.field = layout_guidance(sc.layout, self.targets_w, map_cfg or GuidanceMapCfg())

    def reset(self, mask=None) -> None:
        """Stateless."""

    def act(self, proprio: torch.Tensor, rays: torch.Tensor) -> torch.Tensor:
        self.check_inputs((proprio, rays))
        w = self.worlds
        pos, yaw, goal_w = w.inner.base_pos_w[:, :2].cpu(), w.inner.base_yaw_rad.cpu(), w.goal_w
        n, t = self.targets_w.shape[:2]
        target = (self.targets_w - goal_w[:, None, :]).norm(dim=-1).argmin(dim=1)  # the field of the current goal
        path_w = path_ahead(self.field, torch.arange(n) * t + target, pos, goal_w, self.path_points)
        return follow_command(_to_yaw_frame(path_w - pos[:, None, :], yaw), proprio[:, 6:8], w.clearance, self.cfg)


def check_servable(scenario: str, mesh_scene: str, label: str) -> None:
    """One-line ReasanError where the map expert (the system ``label``) has no map: a mesh scene has no obstacle
    primitives to grid."""
    if scenario == "mesh":
        raise ReasanError(f"{label}: the mesh scene {mesh_scene!r} has no occupancy grid (no obstacle "
                          f"primitives to build the expert's guidance from); run the expert in scasparse, scadense, "
                          f"maze, dymaze, hold or multirobot")
