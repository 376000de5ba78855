"""What the shield and navigation tasks share: the config of a robot that senses the 180-ray fan and walks
under a velocity command in either fidelity, and building its Body."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from reasan.artifacts import resolve_model_file
from reasan.deploy.model_check import check_model
from reasan.errors import ReasanError
from reasan.paths import resolve_model_path
from reasan.tasks.bodies import Body, KinematicBody, PhysicsBody, loco_policy_path

FIDELITIES = ("kinematic", "physics")


@dataclass
class RayTaskCfg:
    num_envs: int = 1024
    seed: int = 0
    fidelity: str = "kinematic"
    """kinematic (fitted planar response; fast) or physics (the frozen loco policy in MuJoCo)."""
    loco_model: str = "models/loco"
    response_model: str = ""
    """Kinematic response JSON; empty = <loco_model>/response.json."""
    backend: str | None = None
    sim_device: str = "cuda"
    num_threads: int = 0
    domain_rand: bool = True
    kinematic_randomize: float = 0.1
    episode_length_s: float = 20.0
    ray_noise: float = 0.05
    ray_clip_m: float = 3.0
    critic_ray_clip_m: float = 6.0
    ttc_max_s: float = 3.0
    ttc_temperature: float = 1e-4
    base_contact_threshold_n: float = 1.0
    min_upright_gravity_z: float = 0.75
    undesired_force_limit_n: float = 5.0
    ang_vel_noise: float = 0.2
    gravity_noise: float = 0.05


def response_path(cfg: RayTaskCfg) -> Path:
    return resolve_model_path(cfg.response_model or Path(cfg.loco_model) / "response.json")


def check_loco_model(cfg: RayTaskCfg, slot: str) -> None:
    """Raise unless cfg.loco_model is a loco model of this version's interface (reasan.deploy.model_check); before
    any work: always in physics fidelity; in kinematic fidelity, which runs only its response model, where the path
    holds a policy (the trained module records it as its lower module)."""
    path = resolve_model_path(cfg.loco_model)
    if cfg.fidelity != "physics":
        try:
            resolve_model_file(path, "policy")
        except ReasanError:
            return
    check_model(loco_policy_path(path), "loco", slot)


def make_body(cfg: RayTaskCfg, num_obstacle_slots: int) -> Body:
    """The robot of cfg.fidelity for cfg.num_envs worlds with room for this many obstacles per world."""
    if cfg.fidelity == "physics":
        return PhysicsBody(cfg.num_envs, num_obstacle_slots, Path(cfg.loco_model), cfg.seed, cfg.backend,
                           cfg.sim_device, cfg.num_threads, cfg.domain_rand)
    from reasan.sim.kinematic import ResponseModel

    device = cfg.sim_device if cfg.sim_device.startswith("cuda") and torch.cuda.is_available() else "cpu"
    gen = torch.Generator(device=device).manual_seed(cfg.seed + 1)
    return KinematicBody(cfg.num_envs, ResponseModel.load(response_path(cfg)), device, gen, cfg.kinematic_randomize)


def response_lag_s(cfg: RayTaskCfg, body: Body) -> torch.Tensor:
    """(N,) each robot's planar velocity time constant, s: the kinematic body's own randomised rates, else the
    loco's fitted response (the physics robot follows it)."""
    from reasan.experts.safety import lag_from_response

    if isinstance(body, KinematicBody):
        return body.sim.time_constant_s()[:, :2].mean(dim=1)
    return torch.full((cfg.num_envs,), lag_from_response(response_path(cfg)))


class RaySensing:
    """Observation pieces the shield and navigation envs share (mixed into BatchedEnv subclasses that have
    ``body``, ``cfg`` (a RayTaskCfg), ``ray_dist_m`` (N, 180) and ``_rand``)."""

    def gyro_gravity_obs(self, noise: bool = True) -> torch.Tensor:
        """(N, 6): base angular velocity x 0.25 and projected gravity, + U(+-noise) each when noise."""
        b, cfg = self.body, self.cfg
        gyro, grav = b.base_ang_vel_b * 0.25, b.projected_gravity
        if noise:
            gyro = gyro + self._rand(-cfg.ang_vel_noise, cfg.ang_vel_noise, gyro.shape)
            grav = grav + self._rand(-cfg.gravity_noise, cfg.gravity_noise, grav.shape)
        return torch.cat([gyro, grav], dim=1)

    def ray_obs(self, noise: bool = True) -> torch.Tensor:
        """(N, 180): min over layers, clipped, / clip, + U(+-ray_noise) when noise."""
        rays = self.ray_dist_m / self.cfg.ray_clip_m
        if noise and self.cfg.ray_noise > 0:
            rays = rays + self._rand(-self.cfg.ray_noise, self.cfg.ray_noise, rays.shape)
        return rays
