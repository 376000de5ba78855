"""A shield without learning over the rays alone: the predictive expert (reasan.experts.predictive) on the ray hits.

The nearest hit of each group of neighbouring rays is a point obstacle (``points`` of them: 36 points 5 degrees
apart stand in for the surfaces between them, 26 cm apart at the 3 m clip, closer than the robot's width). A point
moves only where its sector of the fan moves: the sector's range rate with the robot's own motion taken out, as the
ray barrier filter estimates it (reasan.experts.ray_cbf), along the ray; so a chaser closing in is seen, one
crossing the fan sideways is not.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import torch

from reasan.experts.predictive import PredictiveExpertCfg, check_cfg, predictive_command
from reasan.experts.ray_cbf import COMMAND, PREVIOUS_OUTPUT, YAW_RATE, YAW_RATE_SCALE, RayCbfCfg, RayCbfShield
from reasan.experts.safety import Constraints
from reasan.errors import ReasanError
from reasan.interface import NUM_RAYS, RAY_CLIP_M


@dataclass
class RayPredictiveCfg:
    predictive: PredictiveExpertCfg = field(default_factory=PredictiveExpertCfg)
    rays: RayCbfCfg = field(default_factory=RayCbfCfg)
    """The sectors and range-rate filter that give the hits their velocities (its barrier settings are unused)."""
    points: int = 36
    """Point obstacles: the nearest hit of each of this many groups of neighbouring rays (divides the 180 rays)."""


class RayPredictiveShield(RayCbfShield):
    """The predictive filter over the rays as a shield policy: ``act(proprio (B, 12), rays (B, 180) / 3 m)``."""

    def __init__(self, batch: int, cfg: RayPredictiveCfg | None = None, device: str | torch.device = "cpu"):
        self.predictive_cfg = cfg or RayPredictiveCfg()
        check_cfg(self.predictive_cfg.predictive)
        if self.predictive_cfg.points < 1 or NUM_RAYS % self.predictive_cfg.points:
            raise ReasanError(f"ray predictive: points={self.predictive_cfg.points} must divide the {NUM_RAYS} rays")
        rays = self.predictive_cfg.rays  # its velocity estimate follows the predictive filter's lag
        lag = self.predictive_cfg.predictive.lag_s
        super().__init__(batch, dataclasses.replace(rays, expert=dataclasses.replace(rays.expert, lag_s=lag)), device)

    @staticmethod
    def for_loco(batch: int, loco_model, cfg: RayPredictiveCfg | None = None, device="cpu") -> "RayPredictiveShield":
        """A filter that knows the lag of the loco at ``loco_model`` (its response.json, where it has one)."""
        cfg = cfg or RayPredictiveCfg()
        lag = RayCbfShield.for_loco(1, loco_model, cfg.rays).cfg.expert.lag_s
        cfg = dataclasses.replace(cfg, predictive=dataclasses.replace(cfg.predictive, lag_s=lag))
        return RayPredictiveShield(batch, cfg, device)

    def point_constraints(self, rays_m: torch.Tensor, sectors: Constraints) -> Constraints:
        """The nearest hit of each group of rays (N, points) as a point obstacle, moving with its sector's range rate
        along its ray."""
        n, rays = rays_m.shape
        groups = self.predictive_cfg.points
        rays_m, k = rays_m.reshape(n, groups, -1).min(dim=2)
        ray = k + torch.arange(groups, device=rays_m.device)[None, :] * (rays // groups)  # (N, P) the ray of each
        along = self.ray_dirs_b[ray]
        speed = (sectors.velocity_b * -sectors.normal_b).sum(-1)  # (N, S) outward +
        sector = ray // (rays // sectors.distance_m.shape[1])
        speed, moving = torch.gather(speed, 1, sector), torch.gather(sectors.dynamic, 1, sector)
        hit = rays_m < RAY_CLIP_M - 1e-3
        return Constraints(normal_b=-along, distance_m=torch.where(hit, rays_m, torch.full_like(rays_m, float("inf"))),
                           velocity_b=torch.where(moving, speed, 0.0)[..., None] * along, dynamic=moving & hit,
                           radius_m=torch.zeros_like(rays_m))

    def act(self, proprio: torch.Tensor, rays: torch.Tensor) -> torch.Tensor:
        proprio, rays_m, sectors = self.sense(proprio, rays)
        cfg = self.predictive_cfg.predictive
        vel_b = torch.cat([self.velocity_b, proprio[:, YAW_RATE:YAW_RATE + 1] / YAW_RATE_SCALE], dim=1)
        return predictive_command(proprio[:, COMMAND], vel_b, self.point_constraints(rays_m, sectors), cfg,
                                  lag_s=cfg.lag_s, use_planes=False, previous=proprio[:, PREVIOUS_OUTPUT])
