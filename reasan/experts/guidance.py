"""An expert with the map: the velocity command that follows a scene's guidance field towards the goal.

From the robot's cell the field's descent is walked a few cells ahead (``path_ahead``: cell centres, the goal in
place of the goal cell); the command heads for the point ``lookahead_m`` along that path from the robot's
projection onto it (``carrot``), which rounds corners and staircases that the local cell direction zigzags
through. Its speed is the nav's limit, lowered near the goal, near obstacles (the clearance) and while the
travel direction is far from the robot's front; the yaw rate turns the robot towards the travel direction (the
loco walks forward best and turns slowly, so the yaw gain is high). All functions are batched over worlds and
work in the robot's yaw frame (robot at the origin, +x its front) unless a name says _w.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from reasan.errors import ReasanError
from reasan.scene.guidance import BatchedGuidance


@dataclass
class GuidanceExpertCfg:
    max_speed_m_s: float = 2.5
    """Speed along a straight, clear path (the loco's forward limit: ScaSparse's 10-15 m in 15 s need ~1 m/s on
    average, and the shield takes about a third off a fast command among obstacles)."""
    lookahead_m: float = 1.0
    """Arc length along the field's path from the robot's projection to the point the command heads for."""
    goal_speed_gain_1_s: float = 1.0
    """Speed at most this x the goal distance beyond hold_radius_m (slows into the goal)."""
    hold_radius_m: float = 0.0
    """Within this of the goal the speed gain is hold_speed_gain_1_s (continuous at the radius): a robot the shield
    pushes off its goal comes back slowly instead of walking into what it dodged (Hold)."""
    hold_speed_gain_1_s: float = 1.0
    stop_radius_m: float = 0.3
    """Within this of the goal the robot no longer turns."""
    slow_clearance_m: float = 0.3
    full_speed_clearance_m: float = 0.8
    """Clearance (base centre to the nearest obstacle footprint) from which the speed ramps up linearly to full (a
    maze corridor's ~0.8 m is clear enough: corners, below, slow the robot there)."""
    corner_speed_m_s: float = 0.8
    """Speed cap where the path turns by a right angle within corner_lookahead_m past the carrot; linear in the
    turn up to max_speed_m_s on a straight path (corners, not open ground, are where a fast robot crashes)."""
    corner_lookahead_m: float = 2.0
    min_speed_fraction: float = 0.3
    """Speed fraction kept at or below slow_clearance_m (the shield keeps it off the obstacle)."""
    misaligned_speed_fraction: float = 0.6
    """Speed fraction when the travel direction is straight behind; linear in the heading error up to it. The robot
    walks sideways or backwards while it turns (waiting for the turn would take seconds)."""
    yaw_gain: float = 3.0
    """w_z = yaw_gain x heading error of the travel direction, rad/s per rad."""
    max_yaw_rate_rad_s: float = 3.0
    """The loco's own limit (the shipped loco reaches about +-2.9 rad/s there, models/loco/response.json)."""
    yield_range_m: float = 0.0
    """A moving obstacle (its centre) within this distance ahead of the robot and inside the travel corridor caps
    the speed, from yield_speed_m_s at yield_min_m up to full at this range: what the robot meets slowly, the
    shield has time to dodge (two robots head-on close at twice the speed). 0 turns it off."""
    yield_min_m: float = 1.0
    yield_speed_m_s: float = 0.6
    yield_corridor_m: float = 1.0
    """Half-width of the corridor ahead, about the travel direction, m."""
    yield_closing_m_s: float = 0.3
    """Only obstacles that come towards the robot along its travel direction faster than this count (those that
    cross its way or lead it are the shield's)."""
    max_lateral_m_s: float = 1.0
    max_backward_m_s: float = 0.8
    """The velocity is scaled down (its direction kept) to these limits of the loco's comfortable box."""


def check_cfg(cfg: GuidanceExpertCfg) -> None:
    """One-line ReasanError for values the expert cannot work with."""
    for name in ("max_speed_m_s", "lookahead_m", "goal_speed_gain_1_s", "max_lateral_m_s", "max_backward_m_s",
                 "corner_speed_m_s", "corner_lookahead_m"):
        if not getattr(cfg, name) > 0.0:
            raise ReasanError(f"guidance expert: {name}={getattr(cfg, name)} must be positive (set expert.{name})")
    if not cfg.full_speed_clearance_m > cfg.slow_clearance_m:
        raise ReasanError(f"guidance expert: full_speed_clearance_m={cfg.full_speed_clearance_m} must exceed "
                          f"slow_clearance_m={cfg.slow_clearance_m}")
    for name in ("min_speed_fraction", "misaligned_speed_fraction"):
        if not 0.0 <= getattr(cfg, name) <= 1.0:
            raise ReasanError(f"guidance expert: {name}={getattr(cfg, name)} must lie in [0, 1]")
    if cfg.yield_range_m > 0.0 and not cfg.yield_range_m > cfg.yield_min_m:
        raise ReasanError(f"guidance expert: yield_range_m={cfg.yield_range_m} must exceed yield_min_m="
                          f"{cfg.yield_min_m} (or be 0: no yielding)")
    for name in ("yaw_gain", "max_yaw_rate_rad_s", "stop_radius_m", "hold_radius_m", "hold_speed_gain_1_s",
                 "yield_range_m", "yield_min_m", "yield_speed_m_s", "yield_corridor_m"):
        if getattr(cfg, name) < 0.0:
            raise ReasanError(f"guidance expert: {name}={getattr(cfg, name)} must not be negative")


def path_ahead(field: BatchedGuidance, ids: torch.Tensor, points_w: torch.Tensor, goal_w: torch.Tensor,
               num_points: int) -> torch.Tensor:
    """(k, num_points, 2) the field's path from each point, in the field's frame, m: the centres of the point's
    cell and the next num_points - 1 cells of the descent of entry ids (k,) at points_w (k, 2), with goal_w (k, 2)
    in place of the goal cell (the path stays there once it arrives). Where the field has no way from the point
    (outside the grid, unreachable or blocked cell) every path point is the goal: the straight line to it."""
    if num_points < 2:
        raise ReasanError(f"the guidance expert's path needs at least 2 points, got {num_points}")
    dev = field.direction.device
    ids = torch.as_tensor(ids, dtype=torch.long, device=dev).reshape(-1)
    points_w, goal_w = points_w.to(dev, torch.float32), goal_w.to(dev, torch.float32)
    h, w = field.shape
    origin = field.origin_xy_m[ids]
    rel = (points_w - origin) / field.cell_m
    inside = (rel[:, 0] >= 0) & (rel[:, 0] < w) & (rel[:, 1] >= 0) & (rel[:, 1] < h)
    col = rel[:, 0].floor().long().clamp(0, w - 1)
    row = rel[:, 1].floor().long().clamp(0, h - 1)
    served = inside & (field.distance[ids, row, col] >= 0)
    points = []
    for _ in range(num_points):
        centre = origin + (torch.stack([col, row], dim=1).float() + 0.5) * field.cell_m
        at_goal = field.distance[ids, row, col] == 0
        points.append(torch.where(at_goal[:, None], goal_w, centre))
        step = field.direction[ids, row, col].round().long()  # axis-aligned unit moves, zero at the goal
        col = (col + step[:, 0]).clamp(0, w - 1)
        row = (row + step[:, 1]).clamp(0, h - 1)
    path = torch.stack(points, dim=1)
    return torch.where(served[:, None, None], path, goal_w[:, None, :].expand_as(path))


def carrot(path_b: torch.Tensor, lookahead_m: float) -> torch.Tensor:
    """(N, 2) the point lookahead_m along the polyline path_b (N, P, 2) (robot frame, robot at the origin) from
    the robot's projection onto its first segment; the path's end where it is shorter."""
    seg = path_b[:, 1:] - path_b[:, :-1]  # (N, P-1, 2)
    seg_len = seg.norm(dim=-1)
    first = seg[:, 0]
    t = (-(path_b[:, 0] * first).sum(-1) / first.square().sum(-1).clamp(min=1e-12)).clamp(0.0, 1.0)
    s_target = t * seg_len[:, 0] + lookahead_m
    cum = torch.cat([torch.zeros_like(seg_len[:, :1]), seg_len.cumsum(dim=1)], dim=1)  # (N, P)
    j = (cum[:, 1:-1] <= s_target[:, None]).sum(dim=1)  # the segment holding the target, (N,)
    start = torch.gather(cum, 1, j[:, None]).squeeze(1)
    length = torch.gather(seg_len, 1, j[:, None]).squeeze(1)
    frac = ((s_target - start) / length.clamp(min=1e-9)).clamp(0.0, 1.0)
    take = lambda t: torch.gather(t, 1, j[:, None, None].expand(-1, 1, 2)).squeeze(1)  # noqa: E731
    return take(path_b[:, :-1]) + frac[:, None] * take(seg)


def yield_cap(moving_b: torch.Tensor, travel: torch.Tensor, cfg: GuidanceExpertCfg) -> torch.Tensor:
    """(N,) speed cap, m/s, from the moving obstacles moving_b (N, K, 4) (centre, velocity; yaw frame; far away
    where a slot is empty) and the unit travel direction (N, 2): the nearest one ahead inside the corridor that
    comes towards the robot sets it."""
    centre, vel = moving_b[..., :2], moving_b[..., 2:]
    along = (centre * travel[:, None, :]).sum(-1)
    across = (centre[..., 0] * travel[:, None, 1] - centre[..., 1] * travel[:, None, 0]).abs()
    closing = -(vel * travel[:, None, :]).sum(-1)
    ahead = (along > 0.0) & (across < cfg.yield_corridor_m) & (closing > cfg.yield_closing_m_s)
    nearest = torch.where(ahead, along, torch.full_like(along, math.inf)).amin(dim=1)
    ramp = ((nearest - cfg.yield_min_m) / (cfg.yield_range_m - cfg.yield_min_m)).clamp(0.0, 1.0)
    return cfg.yield_speed_m_s + (cfg.max_speed_m_s - cfg.yield_speed_m_s) * ramp


def follow_command(path_b: torch.Tensor, goal_b: torch.Tensor, clearance_m: torch.Tensor,
                   cfg: GuidanceExpertCfg, moving_b: torch.Tensor | None = None) -> torch.Tensor:
    """(N, 3) command (v_x, v_y, w_z) along the path path_b (N, P, 2) from the goal goal_b (N, 2) and the
    clearance (N,), m, all in the robot's yaw frame (module docstring); moving_b (N, K, 4), the moving obstacles'
    centres and velocities, for yield_range_m."""
    target = carrot(path_b, cfg.lookahead_m)
    reach = target.norm(dim=1)
    travel = target / reach.clamp(min=1e-6)[:, None]
    heading = torch.atan2(travel[:, 1], travel[:, 0])
    goal_m = goal_b.norm(dim=1)
    speed = (cfg.hold_speed_gain_1_s * goal_m.clamp(max=cfg.hold_radius_m)
             + cfg.goal_speed_gain_1_s * (goal_m - cfg.hold_radius_m).clamp(min=0.0)).clamp(max=cfg.max_speed_m_s)
    ramp = (clearance_m - cfg.slow_clearance_m) / (cfg.full_speed_clearance_m - cfg.slow_clearance_m)
    speed = speed * ramp.clamp(cfg.min_speed_fraction, 1.0)
    beyond = carrot(path_b, cfg.lookahead_m + cfg.corner_lookahead_m) - target
    ahead = beyond / beyond.norm(dim=1).clamp(min=1e-6)[:, None]
    turn = torch.acos((ahead * travel).sum(dim=1).clamp(-1.0, 1.0)) * (beyond.norm(dim=1) > 1e-3)  # (N,) rad
    straightness = (1.0 - turn / (0.5 * math.pi)).clamp(min=0.0)  # 1 on a straight path, 0 at a right angle or more
    corner_cap = cfg.corner_speed_m_s + (cfg.max_speed_m_s - cfg.corner_speed_m_s) * straightness
    speed = torch.minimum(speed, corner_cap)
    if cfg.yield_range_m > 0.0 and moving_b is not None and moving_b.shape[1] > 0:
        speed = torch.minimum(speed, yield_cap(moving_b, travel, cfg))
    speed = speed * (1.0 - (1.0 - cfg.misaligned_speed_fraction) * heading.abs() / math.pi)
    v = speed[:, None] * travel * (reach > 1e-6)[:, None]
    # scale, not clip: a clipped component would turn the velocity off the path
    scale = torch.minimum(cfg.max_lateral_m_s / v[:, 1].abs().clamp(min=1e-9),
                          cfg.max_backward_m_s / (-v[:, 0]).clamp(min=1e-9)).clamp(max=1.0)
    wz = (cfg.yaw_gain * heading).clamp(-cfg.max_yaw_rate_rad_s, cfg.max_yaw_rate_rad_s) * (goal_m > cfg.stop_radius_m)
    return torch.cat([v * scale[:, None], wz[:, None]], dim=1)
