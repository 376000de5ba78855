"""The robot under a velocity command, in either fidelity, for the shield and navigation tasks.

Both bodies take a (v_x, v_y, w_z) command per world each 50 Hz step and expose the same base state and
contact summary, so the upper tasks run the same rewards, rays and curricula on either:
- PhysicsBody: the frozen locomotion policy walks the MuJoCo Go2 among mocap obstacles (the paper's setup);
- KinematicBody: the planar response model of reasan.sim.kinematic with footprint collisions.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from pathlib import Path

import torch

from reasan.errors import ReasanError
from reasan.geometry import yaw_from_quat
from reasan.paths import resolve_model_path
from reasan.robots.go2 import go2
from reasan.scene.layouts import ObstacleLayout
from reasan.sim.kinematic import KinematicSim, ResponseModel


COLLISION_FORCE_N = 0.1
"""An undesired body pressing harder than this counts as one collision (the release's threshold)."""


@dataclass
class Contacts:
    """Per world (N,): undesired bodies touching (count), the largest undesired-body force and the base force, N."""

    undesired_count: torch.Tensor
    undesired_max_n: torch.Tensor
    base_n: torch.Tensor


class Body(abc.ABC):
    """N robots; state tensors (N, ...) after the last ``step``: ``base_pos_w`` (N, 3) m, ``base_yaw_rad`` (N,),
    ``base_lin_vel_b`` (N, 3) m/s and ``base_ang_vel_b`` (N, 3) rad/s in the base frame, ``projected_gravity`` (N, 3)."""

    sim: object
    """What BatchedEnv steps within: num_worlds, device, backend, env_step_context()."""

    @abc.abstractmethod
    def reset(self, world_ids: torch.Tensor, yaw_rad: torch.Tensor) -> None:
        """Stand the robots of these worlds at their world origin with this heading, lower policies reset."""

    @abc.abstractmethod
    def step(self, command: torch.Tensor) -> torch.Tensor:
        """Walk one policy step under command (N, 3) (clamped to the loco limits); return the unstable mask (N,)."""

    @abc.abstractmethod
    def write_obstacles(self, world_ids: torch.Tensor, layout: ObstacleLayout) -> None:
        """These worlds' obstacles (layout rows for world_ids) from now on."""

    @abc.abstractmethod
    def move_obstacles(self, slots: torch.Tensor, center_xy_m: torch.Tensor, yaw_rad: torch.Tensor) -> None:
        """Move the obstacles in these slot indices (D,) of every world: centres (N, D, 2), yaw (N, D)."""

    @abc.abstractmethod
    def contacts(self, layout: ObstacleLayout) -> Contacts:
        """Undesired contacts of the last step against the current obstacles."""


class KinematicBody(Body):
    def __init__(self, num_worlds: int, response: ResponseModel, device, generator: torch.Generator, randomize: float):
        self.sim = KinematicSim(num_worlds, response, device, generator, randomize)
        self._refresh()

    def _refresh(self) -> None:
        sim, n = self.sim, self.sim.num_worlds
        height = torch.full((n, 1), sim.base_height_m, device=sim.device)
        self.base_pos_w = torch.cat([sim.pos_xy_w, height], dim=1)
        self.base_yaw_rad = sim.yaw_rad
        zero = torch.zeros(n, device=sim.device)
        self.base_lin_vel_b = torch.stack([sim.vel_b[:, 0], sim.vel_b[:, 1], zero], dim=1)
        self.base_ang_vel_b = torch.stack([zero, zero, sim.vel_b[:, 2]], dim=1)
        self.projected_gravity = torch.stack([zero, zero, -torch.ones_like(zero)], dim=1)

    def reset(self, world_ids, yaw_rad):
        self.sim.reset(world_ids, torch.zeros(int(world_ids.numel()), 2, device=self.sim.device), yaw_rad)
        self._refresh()

    def step(self, command):
        unstable = self.sim.step(command)
        self._refresh()
        return unstable

    def write_obstacles(self, world_ids, layout):
        """Nothing to mirror: collisions are tested against the env's layout directly."""

    def move_obstacles(self, slots, center_xy_m, yaw_rad):
        """Nothing to mirror (see write_obstacles)."""

    def contacts(self, layout):
        inside = layout.signed_distance(self.sim.footprint_w()) < 0.0  # (N, P)
        count = inside.sum(dim=1).float()
        # an obstacle is immovable: any overlap is a hard collision (physics reads newtons, here it is 1 kN)
        return Contacts(count, 1000.0 * (count > 0).float(), torch.zeros_like(count))


def loco_policy_path(loco_model: Path) -> Path:
    """The file a frozen loco runs from: the torch form of a folder (batched torch is faster than ONNX
    Runtime for thousands of worlds; reasan.artifacts.resolve_model_file), else the path as given."""
    from reasan.artifacts import resolve_model_file

    loco_model = Path(loco_model)
    if loco_model.is_dir():
        try:
            return resolve_model_file(loco_model, "policy", "torch")
        except ReasanError:
            pass  # an exported folder with only the ONNX file: load_policy takes it
    return loco_model


class PhysicsBody(Body):
    """The frozen loco policy (one LSTM state per world) walking the MuJoCo Go2 among mocap obstacles.

    The loco observation is built noise-free, with the command clamped to the loco limits (paper Sec. III-B).
    """

    def __init__(self, num_worlds: int, num_obstacle_slots: int, loco_model: Path, seed: int, backend: str | None,
                 sim_device: str, num_threads: int, domain_rand: bool, mesh_scene=None):
        from reasan.policies.frozen import clamp_loco_command, load_frozen
        from reasan.scene.obstacles import ObstaclePool, go2_model_with_obstacles
        from reasan.sim import make_sim
        from reasan.tasks.loco import LocoEnv, go2_pd_joints
        from reasan.tasks.loco_cfg import LocoEnvCfg

        loco_model = resolve_model_path(loco_model)
        model = go2_model_with_obstacles(num_obstacle_slots, mesh_scene)  # mesh_scene: reasan.scene.mesh_scene
        self.sim = make_sim(model, num_worlds, go2_pd_joints(model), backend=backend, device=sim_device,
                            num_threads=num_threads)
        cfg = LocoEnvCfg(num_envs=num_worlds, seed=seed, backend=backend, sim_device=sim_device)
        cfg.domain_rand.enabled = domain_rand
        cfg.domain_rand.push_vel_m_s = 0.0  # pushes would be collisions the shield cannot avoid
        self.loco = LocoEnv(cfg, self.sim)
        self.policy = load_frozen(loco_policy_path(loco_model), "loco", num_worlds, device=self.sim.device,
                                  slot="the physics fidelity's frozen loco")
        self._clamp = clamp_loco_command
        self.pool = ObstaclePool(self.sim)
        names = self.sim.contact_body_names
        self._undesired = torch.tensor([names.index(b) for b in go2.UNDESIRED_CONTACT_BODIES], device=self.sim.device)
        self._base = names.index(go2.BASE_BODY)
        self._refresh()

    def _refresh(self) -> None:
        loco = self.loco
        self.base_pos_w = loco.base_pos_w
        self.base_yaw_rad = yaw_from_quat(loco.base_quat_w)
        self.base_lin_vel_b = loco.base_lin_vel_b
        self.base_ang_vel_b = loco.base_ang_vel_b
        self.projected_gravity = loco.projected_gravity

    def reset(self, world_ids, yaw_rad):
        self.loco.reset_robots(world_ids, yaw_rad)
        self.policy.reset(world_ids)
        self._refresh()

    @torch.inference_mode()
    def step(self, command):
        self.loco.commands.copy_(self._clamp(command))
        joint_actions = self.policy.act(self.loco.actor_obs_clean()).to(self.sim.device)
        unstable = self.loco.drive(joint_actions)
        self._refresh()
        return unstable

    def write_obstacles(self, world_ids, layout):
        self.pool.write(world_ids, layout.kind, layout.center_xy_m, layout.half_extent_m, layout.yaw_rad, layout.height_m)

    def move_obstacles(self, slots, center_xy_m, yaw_rad):
        self.pool.set_poses(None, center_xy_m, yaw_rad, slots)

    def contacts(self, layout):
        force = self.sim.contact_force_max_n.float()
        undesired = force[:, self._undesired]
        return Contacts((undesired > COLLISION_FORCE_N).sum(dim=1).float(), undesired.max(dim=1).values, force[:, self._base])
