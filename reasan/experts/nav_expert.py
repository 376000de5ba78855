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

HEAD_DIM = 4
"""goal (x, y) in the yaw frame, m (2); clearance, m (1); K, the number of moving-obstacle slots (1); then the K
moving obstacles' centres (x, y, m) and velocities (v_x, v_y, m/s), and the path points (x, y, m), all in the yaw
frame."""
PER_MOVING = 4
FAR_M = 1e3
"""Where the observation puts what is infinitely far (no obstacle; an empty moving slot): it must be finite."""


def _to_yaw_frame(xy_w: torch.Tensor, yaw_rad: torch.Tensor) -> torch.Tensor:
    """(N, ..., 2) world-frame offsets rotated by -yaw (N,)."""
    c, s = torch.cos(yaw_rad), torch.sin(yaw_rad)
    c, s = c.reshape(-1, *[1] * (xy_w.ndim - 2)), s.reshape(-1, *[1] * (xy_w.ndim - 2))
    return torch.stack([c * xy_w[..., 0] + s * xy_w[..., 1], -s * xy_w[..., 0] + c * xy_w[..., 1]], dim=-1)


def moving_in_yaw_frame(center_w: torch.Tensor, vel_w: torch.Tensor, active: torch.Tensor, pos_w: torch.Tensor,
                        yaw_rad: torch.Tensor) -> torch.Tensor:
    """(N, K, 4) the moving obstacles' centres center_w (N, K, 2) relative to the robots at pos_w (N, 2) with yaw
    (N,) and their velocities vel_w (N, K, 2), in the robots' yaw frames; FAR_M ahead and still where ``active``
    (N, K) is off."""
    rel = _to_yaw_frame(center_w - pos_w[:, None, :], yaw_rad)
    moving = torch.cat([rel, _to_yaw_frame(vel_w, yaw_rad)], dim=-1)
    far = torch.tensor([FAR_M, FAR_M, 0.0, 0.0], dtype=moving.dtype, device=moving.device)
    return torch.where(active[..., None], moving, far)


def pack(goal_b: torch.Tensor, clearance_m: torch.Tensor, path_b: torch.Tensor,
         moving_b: torch.Tensor) -> torch.Tensor:
    """(N, HEAD_DIM + 4 K + 2 P) from goal_b (N, 2), clearance_m (N,), path_b (N, P, 2) and the moving obstacles
    moving_b (N, K, 4); a clearance beyond the obstacles (+inf) is written as FAR_M."""
    k = torch.full_like(clearance_m, float(moving_b.shape[1]))
    return torch.cat([goal_b, clearance_m.clamp(max=FAR_M)[:, None], k[:, None], moving_b.flatten(1),
                      path_b.flatten(1)], dim=1)


def unpack(obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The inverse of pack: goal_b, clearance_m, path_b, moving_b."""
    k = int(obs[0, 3]) if obs.shape[0] else 0  # the same in every row: the env's slot count
    n, split = obs.shape[0], HEAD_DIM + PER_MOVING * k
    return obs[:, 0:2], obs[:, 2], obs[:, split:].reshape(n, -1, 2), obs[:, HEAD_DIM:split].reshape(n, k, PER_MOVING)


class GuidanceExpertModel(ExpertTeacher):
    """The map expert over the nav task's "expert" group (reasan.experts.teacher.ExpertTeacher)."""

    name = "guidance expert"
    cfg_type = GuidanceExpertCfg
    check = staticmethod(check_cfg)

    def forward(self, obs, masks=None, hidden_state=None, stochastic_output: bool = False) -> torch.Tensor:
        goal_b, clearance_m, path_b, moving_b = unpack(obs[EXPERT_GROUP])
        return follow_command(path_b, goal_b, clearance_m, self.cfg, moving_b)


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
    slots = env.dynamic_slots
    moving = moving_in_yaw_frame(env.layout.center_xy_m[:, slots], env.motion.velocity_xy, env.layout.kind[:, slots] >= 0,
                                 pos, b.base_yaw_rad)
    return pack(env.goal_b(), clearance, _to_yaw_frame(path_w - pos[:, None, :], b.base_yaw_rad), moving)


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
        lay = w.layout
        moving = moving_in_yaw_frame(lay.center_xy_m[:, w.moving_slots], self._moving_velocity_w(), 
                                     lay.kind[:, w.moving_slots] >= 0, pos, yaw)
        return follow_command(_to_yaw_frame(path_w - pos[:, None, :], yaw), proprio[:, 6:8], w.clearance, self.cfg,
                              moving)

    def _moving_velocity_w(self) -> torch.Tensor:
        """(N, M, 2) world velocities of the scenario's moving slots: the shuttling obstacles, then the other
        robots (their base velocity, turned by their yaw)."""
        w, sc = self.worlds, self.worlds.scene
        vel = torch.zeros(self.batch, len(w.moving_slots), 2)
        if sc.num_dynamic:
            vel[:, :sc.num_dynamic] = w.motion.velocity_xy
        if sc.num_robot_slots:
            robots_w = _yaw_rotate(w.inner.base_lin_vel_b[:, :2].cpu(), w.inner.base_yaw_rad.cpu())
            for i in range(self.batch):
                vel[i, sc.num_dynamic:] = robots_w[w.other_robots(i)]
        return vel


def _yaw_rotate(v_b: torch.Tensor, yaw_rad: torch.Tensor) -> torch.Tensor:
    """(N, 2) yaw-frame vectors v_b (N, 2) in the world frame."""
    c, s = torch.cos(yaw_rad), torch.sin(yaw_rad)
    return torch.stack([c * v_b[:, 0] - s * v_b[:, 1], s * v_b[:, 0] + c * v_b[:, 1]], dim=1)


def check_servable(scenario: str, mesh_scene: str, label: str) -> None:
    """One-line ReasanError where the map expert (the system ``label``) has no map: a mesh scene has no obstacle
    primitives to grid."""
    if scenario == "mesh":
        raise ReasanError(f"{label}: the mesh scene {mesh_scene!r} has no occupancy grid (no obstacle "
                          f"primitives to build the expert's guidance from); run the expert in scasparse, scadense, "
                          f"maze, dymaze, hold or multirobot")
