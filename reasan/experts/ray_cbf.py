"""A shield without learning: the safety expert's barrier filter (reasan.experts.safety) over the 180 rays alone.

The fan is cut into sectors; each sector's nearest hit is one obstacle (its normal points back along the ray). With
``velocities="history"`` an obstacle's speed along its ray comes from the sector's range rate plus the robot's own
velocity along the ray (an estimate: the previous output passed through the loco's first-order lag), low-pass
filtered; a sector whose hit moves faster than ``moving_above_m_s`` gets the moving obstacles' margin. With
``velocities="none"`` every hit is static. It takes the shield's inputs and gives its output, so it stands in for
the learned shield in the shield benchmark and the navigation scenarios.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from reasan.deploy.policy import Policy
from reasan.errors import ReasanError
from reasan.experts.safety import Constraints, SafetyExpertCfg, check_cfg, safe_command
from reasan.interface import NUM_RAYS, RAY_CLIP_M
from reasan.raycast.fan import fan_angles_rad
from reasan.robots.go2 import go2

VELOCITY_SOURCES = ("history", "none")
PROPRIO_DIM = 12
COMMAND, PREVIOUS_OUTPUT = slice(6, 9), slice(9, 12)
"""Where the shield's proprio observation holds the input command and its previous output."""


@dataclass
class RayCbfCfg:
    expert: SafetyExpertCfg = field(default_factory=lambda: SafetyExpertCfg(num_constraints=12))
    sectors: int = 12
    """Sectors of the fan (180 / sectors rays each); each gives at most one constraint."""
    velocities: str = "history"
    moving_above_m_s: float = 0.3
    velocity_smoothing: float = 0.5
    """Weight of the newest range-rate estimate in its low-pass filter."""
    max_obstacle_speed_m_s: float = 2.0


def check_ray_cbf_cfg(cfg: RayCbfCfg) -> None:
    check_cfg(cfg.expert)
    if cfg.velocities not in VELOCITY_SOURCES:
        raise ReasanError(f"CBF velocities={cfg.velocities!r}; valid: {', '.join(VELOCITY_SOURCES)}")
    if cfg.sectors < 1 or NUM_RAYS % cfg.sectors:
        raise ReasanError(f"CBF sectors={cfg.sectors} must divide the {NUM_RAYS} rays")


def sector_hits(rays_m: torch.Tensor, sectors: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Nearest range (N, S) and its ray's heading in the yaw frame (N, S), rad, per sector of the fan (N, 180)."""
    n = rays_m.shape[0]
    per = rays_m.reshape(n, sectors, -1)
    nearest, k = per.min(dim=2)
    angles = fan_angles_rad().to(rays_m.device).reshape(sectors, -1)
    return nearest, torch.gather(angles.expand(n, -1, -1), 2, k[..., None]).squeeze(-1)


class RayCbfShield(Policy):
    """The barrier filter over the rays as a shield policy: ``act(proprio (B, 12), rays (B, 180) / 3 m)``."""

    family = "shield"
    num_actions = 3
    metadata: dict = {}

    def __init__(self, batch: int, cfg: RayCbfCfg | None = None, device: str | torch.device = "cpu"):
        self.cfg = cfg or RayCbfCfg()
        check_ray_cbf_cfg(self.cfg)
        self.batch, self.device = batch, torch.device(device)
        self.input_dims = {"proprio": PROPRIO_DIM, "rays": NUM_RAYS}
        self.obs_dim = PROPRIO_DIM + NUM_RAYS
        s = self.cfg.sectors
        self.previous_m = torch.full((batch, s), float("nan"), device=self.device)
        self.speed_along_m_s = torch.zeros(batch, s, device=self.device)
        self.velocity_b = torch.zeros(batch, 2, device=self.device)
        """The robot's velocity estimate: previous outputs through the loco's lag."""

    @staticmethod
    def for_loco(batch: int, loco_model, cfg: RayCbfCfg | None = None, device="cpu") -> "RayCbfShield":
        """A filter that knows the lag of the loco at ``loco_model`` (its response.json, where it has one)."""
        import dataclasses
        from pathlib import Path

        from reasan.experts.safety import lag_from_response

        cfg = cfg or RayCbfCfg()
        folder = Path(loco_model) if Path(loco_model).is_dir() else Path(loco_model).parent
        response = folder / "response.json"
        if response.is_file():  # else the cfg's own lag stays
            cfg = dataclasses.replace(cfg, expert=dataclasses.replace(cfg.expert, lag_s=lag_from_response(response)))
        return RayCbfShield(batch, cfg, device)

    def reset(self, mask=None) -> None:
        rows = slice(None) if mask is None else torch.as_tensor(mask, device=self.device)
        self.previous_m[rows] = float("nan")
        self.speed_along_m_s[rows] = 0.0
        self.velocity_b[rows] = 0.0

    def constraints(self, rays_m: torch.Tensor) -> Constraints:
        """The sectors' constraints; updates the range-rate filter."""
        cfg = self.cfg
        nearest, heading = sector_hits(rays_m, cfg.sectors)
        along = torch.stack([torch.cos(heading), torch.sin(heading)], dim=-1)  # (N, S, 2) towards the hit
        hit = nearest < RAY_CLIP_M - 1e-3
        if cfg.velocities == "history":
            rate = (nearest - self.previous_m) / go2.POLICY_DT_S
            own = (along * self.velocity_b[:, None, :]).sum(-1)
            fresh = torch.nan_to_num(rate + own, nan=0.0).clamp(-cfg.max_obstacle_speed_m_s, cfg.max_obstacle_speed_m_s)
            seen = hit & torch.isfinite(self.previous_m) & (self.previous_m < RAY_CLIP_M - 1e-3)
            w = cfg.velocity_smoothing
            self.speed_along_m_s = torch.where(seen, w * fresh + (1.0 - w) * self.speed_along_m_s,
                                               torch.zeros_like(fresh))
        self.previous_m = nearest
        moving = self.speed_along_m_s.abs() > cfg.moving_above_m_s
        speed = torch.where(moving, self.speed_along_m_s, torch.zeros_like(self.speed_along_m_s))
        distance = torch.where(hit, nearest, torch.full_like(nearest, float("inf")))
        return Constraints(normal_b=-along, distance_m=distance, velocity_b=speed[..., None] * along, dynamic=moving,
                           radius_m=torch.zeros_like(distance))

    def act(self, proprio: torch.Tensor, rays: torch.Tensor) -> torch.Tensor:
        self.check_inputs((proprio, rays))
        proprio, rays = proprio.to(self.device), rays.to(self.device)
        lag = self.cfg.expert.lag_s
        self.velocity_b += min(go2.POLICY_DT_S / lag, 1.0) * (proprio[:, PREVIOUS_OUTPUT][:, :2] - self.velocity_b)
        cons = self.constraints(rays * RAY_CLIP_M)
        return safe_command(proprio[:, COMMAND], self.velocity_b, cons, self.cfg.expert)
