"""A shield without learning over the rays alone: the predictive expert (reasan.experts.predictive) on the ray hits.

Every ray hit is a point obstacle. A point moves only where its sector of the fan moves: the sector's range rate
with the robot's own motion taken out, as the ray barrier filter estimates it (reasan.experts.ray_cbf), along the
ray; so a chaser closing in is seen, one crossing the fan sideways is not. The hits' 2-degree spacing stands in for
the surfaces between them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import torch

from reasan.experts.predictive import PredictiveExpertCfg, check_cfg, predictive_command
from reasan.experts.ray_cbf import COMMAND, PREVIOUS_OUTPUT, YAW_RATE, YAW_RATE_SCALE, RayCbfCfg, RayCbfShield
from reasan.experts.safety import Constraints
from reasan.interface import RAY_CLIP_M
from reasan.robots.go2 import go2


@dataclass
class RayPredictiveCfg:
    predictive: PredictiveExpertCfg = field(default_factory=PredictiveExpertCfg)
    rays: RayCbfCfg = field(default_factory=RayCbfCfg)
    """The sectors and range-rate filter that give the hits their velocities (its barrier settings are unused)."""


class RayPredictiveShield(RayCbfShield):
    """The predictive filter over the rays as a shield policy: ``act(proprio (B, 12), rays (B, 180) / 3 m)``."""

    def __init__(self, batch: int, cfg: RayPredictiveCfg | None = None, device: str | torch.device = "cpu"):
        self.predictive_cfg = cfg or RayPredictiveCfg()
        check_cfg(self.predictive_cfg.predictive)
        super().__init__(batch, self.predictive_cfg.rays, device)

    @staticmethod
    def for_loco(batch: int, loco_model, cfg: RayPredictiveCfg | None = None, device="cpu") -> "RayPredictiveShield":
        """A filter that knows the lag of the loco at ``loco_model`` (its response.json, where it has one)."""
        cfg = cfg or RayPredictiveCfg()
        lag = RayCbfShield.for_loco(1, loco_model, cfg.rays).cfg.expert.lag_s
        cfg = dataclasses.replace(cfg, predictive=dataclasses.replace(cfg.predictive, lag_s=lag),
                                  rays=dataclasses.replace(cfg.rays, expert=dataclasses.replace(cfg.rays.expert, lag_s=lag)))
        return RayPredictiveShield(batch, cfg, device)

    def point_constraints(self, rays_m: torch.Tensor, sectors: Constraints) -> Constraints:
        """Each ray's hit (N, 180) as a point obstacle, moving with its sector's range rate along the ray."""
        n, rays = rays_m.shape
        per = rays // sectors.distance_m.shape[1]
        along = self.ray_dirs_b.expand(n, -1, -1)
        speed = (sectors.velocity_b * -sectors.normal_b).sum(-1).repeat_interleave(per, dim=1)  # (N, 180) outward +
        moving = sectors.dynamic.repeat_interleave(per, dim=1)
        hit = rays_m < RAY_CLIP_M - 1e-3
        return Constraints(normal_b=-along, distance_m=torch.where(hit, rays_m, torch.full_like(rays_m, float("inf"))),
                           velocity_b=torch.where(moving, speed, 0.0)[..., None] * along, dynamic=moving & hit,
                           radius_m=torch.zeros_like(rays_m))

    def act(self, proprio: torch.Tensor, rays: torch.Tensor) -> torch.Tensor:
        self.check_inputs((proprio, rays))
        proprio, rays = proprio.to(self.device), rays.to(self.device)
        cfg = self.predictive_cfg.predictive
        self.velocity_b += min(go2.POLICY_DT_S / cfg.lag_s, 1.0) * (proprio[:, PREVIOUS_OUTPUT][:, :2] - self.velocity_b)
        rays_m = rays * RAY_CLIP_M
        sectors = self.constraints(rays_m, proprio[:, YAW_RATE] / YAW_RATE_SCALE)
        vel_b = torch.cat([self.velocity_b, proprio[:, YAW_RATE:YAW_RATE + 1] / YAW_RATE_SCALE], dim=1)
        return predictive_command(proprio[:, COMMAND], vel_b, self.point_constraints(rays_m, sectors), cfg,
                                  lag_s=cfg.lag_s, use_planes=False)
