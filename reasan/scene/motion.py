"""Motion of dynamic obstacles, batched over worlds (pure torch; positions are obstacle centres, world xy, m).

- SoftChase (shield training): each obstacle starts U(3, 4) m from the robot at a random bearing and first
  heads through the robot's start point; on arrival (within ``arrive_m`` of its target) it aims past the
  robot's current position, target = position + 2 (robot - position) stretched to at least ``min_leg_m``.
- Ping-pong (Scatter / navigation): obstacles shuttle between two points on a ring around the robot.
Both teleport by speed * dt each step (kinematic, like the release) and resample their speed at each turn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch


@dataclass
class MotionCfg:
    speed_range_m_s: tuple[float, float] = (0.5, 1.2)
    """U(a, b) per leg; the release uses (0.5, 1.5) for play and data collection."""
    start_radius_m: tuple[float, float] = (3.0, 4.0)
    arrive_m: float = 0.5
    min_leg_m: float = 2.0
    mirror_prob: float = 0.1
    """Ping-pong: probability that the far end is the start mirrored through the robot."""


class ObstacleMotion:
    """State of K moving obstacles in N worlds: ``pos`` (N, K, 2), ``target`` (N, K, 2), ``speed`` (N, K) m/s."""

    def __init__(self, num_worlds: int, num_obstacles: int, cfg: MotionCfg, generator: torch.Generator,
                 device="cpu"):
        self.cfg, self.gen, self.device = cfg, generator, device
        self.pos = torch.zeros(num_worlds, num_obstacles, 2, device=device)
        self.target = torch.zeros_like(self.pos)
        self.start = torch.zeros_like(self.pos)
        self.speed = torch.zeros(num_worlds, num_obstacles, device=device)

    def _uniform(self, low: float, high: float, shape) -> torch.Tensor:
        return low + (high - low) * torch.rand(shape, generator=self.gen, device=self.device)

    @property
    def velocity_xy(self) -> torch.Tensor:
        """Current velocity (N, K, 2): speed along the current leg."""
        leg = self.target - self.pos
        return self.speed[..., None] * leg / leg.norm(dim=-1, keepdim=True).clamp(min=1e-6)

    def _advance(self, dt_s: float) -> torch.Tensor:
        """Move toward the targets; return the (N, K) mask of obstacles that arrived."""
        leg = self.target - self.pos
        dist = leg.norm(dim=-1)
        step = (self.speed * dt_s).clamp(max=dist)
        self.pos += leg / dist.clamp(min=1e-6)[..., None] * step[..., None]
        return (self.target - self.pos).norm(dim=-1) < self.cfg.arrive_m


class SoftChase(ObstacleMotion):
    def reset(self, world_ids: torch.Tensor, robot_xy: torch.Tensor) -> None:
        """Start obstacles of ``world_ids`` around the robot (robot_xy (k, 2)), first leg through it."""
        k, n_obst = int(world_ids.numel()), self.pos.shape[1]
        bearing = self._uniform(-math.pi, math.pi, (k, n_obst))
        radius = self._uniform(*self.cfg.start_radius_m, (k, n_obst))
        offset = torch.stack([torch.cos(bearing), torch.sin(bearing)], dim=-1) * radius[..., None]
        self.pos[world_ids] = robot_xy[:, None, :] + offset
        self.target[world_ids] = robot_xy[:, None, :] - offset
        self.speed[world_ids] = self._uniform(*self.cfg.speed_range_m_s, (k, n_obst))

    def step(self, robot_xy: torch.Tensor, dt_s: float) -> None:
        """Advance all worlds by dt_s; robot_xy (N, 2)."""
        arrived = self._advance(dt_s)
        if not bool(arrived.any()):
            return
        chase = 2.0 * (robot_xy[:, None, :] - self.pos)
        length = chase.norm(dim=-1, keepdim=True).clamp(min=1e-6)
        chase = chase / length * length.clamp(min=self.cfg.min_leg_m)
        self.target = torch.where(arrived[..., None], self.pos + chase, self.target)
        self.speed = torch.where(arrived, self._uniform(*self.cfg.speed_range_m_s, self.speed.shape), self.speed)


class PingPong(ObstacleMotion):
    def reset(self, world_ids: torch.Tensor, robot_xy: torch.Tensor, num_active: torch.Tensor,
              through: torch.Tensor | None = None) -> None:
        """Place ring end points around robot_xy (k, 2) for the first num_active (k,) obstacles of each world; in
        the worlds where ``through`` (k,) bool is set, every far end is the start mirrored through the robot."""
        k, n_obst = int(world_ids.numel()), self.pos.shape[1]
        spacing = torch.clamp(2.0 * math.pi / num_active.clamp(min=1).float(), max=math.pi)[:, None]  # (k, 1)
        index = torch.arange(n_obst, device=self.device)[None, :].float()
        angle_a = (index + 0.5) * spacing
        radius = self._uniform(*self.cfg.start_radius_m, (k, n_obst))
        unit = lambda a: torch.stack([torch.cos(a), torch.sin(a)], dim=-1)  # noqa: E731
        a = robot_xy[:, None, :] + unit(angle_a) * radius[..., None]
        b = robot_xy[:, None, :] + unit(angle_a + 2.0 * spacing) * radius[..., None]
        mirrored = torch.rand((k, n_obst), generator=self.gen, device=self.device) < self.cfg.mirror_prob
        if through is not None:
            mirrored |= through[:, None]
        b = torch.where(mirrored[..., None], 2.0 * robot_xy[:, None, :] - a, b)
        self.pos[world_ids], self.start[world_ids], self.target[world_ids] = a, a, b
        self.speed[world_ids] = self._uniform(*self.cfg.speed_range_m_s, (k, n_obst))

    def step(self, dt_s: float) -> None:
        arrived = self._advance(dt_s)
        if not bool(arrived.any()):
            return
        far_end = torch.where(arrived[..., None], self.start, self.target)
        self.start = torch.where(arrived[..., None], self.target, self.start)
        self.target = far_end
        self.speed = torch.where(arrived, self._uniform(*self.cfg.speed_range_m_s, self.speed.shape), self.speed)
