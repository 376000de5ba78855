"""A shield without learning: the safety expert's barrier filter (reasan.experts.safety) over the 180 rays alone.

The fan is cut into sectors; each sector's nearest hit is one obstacle (its normal points back along the ray). With
``velocities="history"`` an obstacle's speed along its ray is the sector's range rate with the robot's own motion
taken out: the previous scan's hit points are moved by the robot's motion since (its velocity estimated from the
previous output through the loco's first-order lag, its turn from the gyro) and the sector's nearest range is
compared with the nearest of those points in the same sector, low-pass filtered. Only a hit that is a local minimum
of the fan counts (else the sector's nearest ray is a surface running on into the next sector, such as a wall,
whose range there changes as the robot walks along it); a sector whose hit moves faster than ``moving_above_m_s``
gets the moving obstacles' margin. With ``velocities="none"`` every hit is static. It takes the shield's inputs and
gives its output, so it stands in for the learned shield in the shield benchmark and the navigation scenarios.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from reasan.deploy.policy import Policy
from reasan.errors import ReasanError
from reasan.experts.safety import Constraints, SafetyExpertCfg, check_cfg, safe_command
from reasan.interface import NUM_RAYS, RAY_CLIP_M, SHIELD_PROPRIO_LAYOUT
from reasan.raycast.fan import fan_angles_rad
from reasan.robots.go2 import go2

VELOCITY_SOURCES = ("history", "none")
PROPRIO_DIM = 12
COMMAND, PREVIOUS_OUTPUT = slice(6, 9), slice(9, 12)
"""Where the shield's proprio observation holds the input command and its previous output."""
YAW_RATE, YAW_RATE_SCALE = 2, SHIELD_PROPRIO_LAYOUT[0][2]
"""The gyro's z in the proprio observation, and its scale there."""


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


def sector_hits(rays_m: torch.Tensor, sectors: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per sector of the fan (N, 180): nearest range (N, S), its ray's heading in the yaw frame (N, S), rad, and
    whether that ray is a local minimum of the whole fan (N, S) bool: an obstacle's nearest point, not a surface
    running on into the next sector."""
    n, rays = rays_m.shape
    per = rays_m.reshape(n, sectors, -1)
    nearest, k = per.min(dim=2)
    ray = k + torch.arange(sectors, device=rays_m.device)[None, :] * per.shape[2]
    left, right = torch.gather(rays_m, 1, (ray - 1) % rays), torch.gather(rays_m, 1, (ray + 1) % rays)
    local_min = (nearest <= left) & (nearest <= right)
    angles = fan_angles_rad().to(rays_m.device).reshape(sectors, -1)
    return nearest, torch.gather(angles.expand(n, -1, -1), 2, k[..., None]).squeeze(-1), local_min


def moved_sector_nearest(points_b: torch.Tensor, shift_b: torch.Tensor, turn_rad: torch.Tensor,
                         sectors: int) -> torch.Tensor:
    """(N, S) nearest range per sector, m, of hit points (N, R, 2) (nan: no hit) seen from a frame moved by shift_b
    (N, 2) and turned by turn_rad (N,) (inf where a sector gets none)."""
    rel = points_b - shift_b[:, None, :]
    c, s = torch.cos(-turn_rad)[:, None], torch.sin(-turn_rad)[:, None]
    x, y = c * rel[..., 0] - s * rel[..., 1], s * rel[..., 0] + c * rel[..., 1]
    rays = points_b.shape[1]
    k = torch.floor((torch.atan2(y, x) + torch.pi) / (2.0 * torch.pi / rays) + 0.5).long() % rays
    rng = torch.hypot(x, y)
    rng = torch.where(torch.isfinite(rng), rng, torch.full_like(rng, torch.inf))
    out = torch.full((points_b.shape[0], sectors), torch.inf, device=points_b.device)
    return out.scatter_reduce(1, k // (rays // sectors), rng, reduce="amin")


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
        self.previous_points_b = torch.full((batch, NUM_RAYS, 2), float("nan"), device=self.device)
        """The previous scan's hits in the previous yaw frame (nan: no hit), m."""
        self.speed_along_m_s = torch.zeros(batch, s, device=self.device)
        self.velocity_b = torch.zeros(batch, 2, device=self.device)
        """The robot's velocity estimate: previous outputs through the loco's lag."""
        angles = fan_angles_rad().to(self.device)
        self.ray_dirs_b = torch.stack([torch.cos(angles), torch.sin(angles)], dim=-1)
        """(180, 2) unit vector of each ray in the yaw frame."""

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
        self.previous_points_b[rows] = float("nan")
        self.speed_along_m_s[rows] = 0.0
        self.velocity_b[rows] = 0.0

    def constraints(self, rays_m: torch.Tensor, yaw_rate_rad_s: torch.Tensor | None = None) -> Constraints:
        """The sectors' constraints from the rays (N, 180), m, and the gyro's yaw rate (N,) (none: not turning);
        updates the range-rate filter."""
        cfg, dt = self.cfg, go2.POLICY_DT_S
        nearest, heading, local_min = sector_hits(rays_m, cfg.sectors)
        along = torch.stack([torch.cos(heading), torch.sin(heading)], dim=-1)  # (N, S, 2) towards the hit
        hit = nearest < RAY_CLIP_M - 1e-3
        if cfg.velocities == "history":
            turn = torch.zeros_like(nearest[:, 0]) if yaw_rate_rad_s is None else yaw_rate_rad_s * dt
            before = moved_sector_nearest(self.previous_points_b, self.velocity_b * dt, turn, cfg.sectors)
            seen = hit & local_min & torch.isfinite(before)
            fresh = torch.where(seen, (nearest - before) / dt, torch.zeros_like(nearest))
            fresh = fresh.clamp(-cfg.max_obstacle_speed_m_s, cfg.max_obstacle_speed_m_s)
            w = cfg.velocity_smoothing
            self.speed_along_m_s = torch.where(seen, w * fresh + (1.0 - w) * self.speed_along_m_s,
                                               torch.zeros_like(fresh))
            points = rays_m[..., None] * self.ray_dirs_b
            self.previous_points_b = torch.where((rays_m < RAY_CLIP_M - 1e-3)[..., None], points,
                                                 torch.full_like(points, float("nan")))
        moving = self.speed_along_m_s.abs() > cfg.moving_above_m_s
        speed = torch.where(moving, self.speed_along_m_s, torch.zeros_like(self.speed_along_m_s))
        distance = torch.where(hit, nearest, torch.full_like(nearest, float("inf")))
        return Constraints(normal_b=-along, distance_m=distance, velocity_b=speed[..., None] * along, dynamic=moving,
                           radius_m=torch.zeros_like(distance))

    def sense(self, proprio: torch.Tensor, rays: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, Constraints]:
        """One step of the shield's inputs (B, 12), (B, 180) / 3 m on this filter's device: proprio, the rays in m
        and the sectors' constraints; updates the velocity estimate (previous outputs through the loco's lag) and
        the range-rate filter."""
        self.check_inputs((proprio, rays))
        proprio, rays = proprio.to(self.device), rays.to(self.device)
        lag = self.cfg.expert.lag_s
        self.velocity_b += min(go2.POLICY_DT_S / lag, 1.0) * (proprio[:, PREVIOUS_OUTPUT][:, :2] - self.velocity_b)
        rays_m = rays * RAY_CLIP_M
        return proprio, rays_m, self.constraints(rays_m, proprio[:, YAW_RATE] / YAW_RATE_SCALE)

    def act(self, proprio: torch.Tensor, rays: torch.Tensor) -> torch.Tensor:
        proprio, _, cons = self.sense(proprio, rays)
        return safe_command(proprio[:, COMMAND], self.velocity_b, cons, self.cfg.expert)
