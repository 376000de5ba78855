"""Predictive safety expert: the command nearest to the input whose predicted path stays clear of every obstacle.

A sampling filter over the same constraints as the barrier expert (reasan.experts.safety.Constraints). Each
candidate is followed over a short horizon: commands held in the body frame (the input, the input slowed, a grid
over the walkable box, all with the input's yaw rate) and, while a chaser is near, runs towards fixed headings that
turn the body to run forward (the loco is fastest forward). The robot's velocity follows the candidate with the
loco's first-order lag and its heading turns with the yaw rate, while each obstacle keeps its velocity. An
obstacle's distance is bounded from below by its tangent line at the nearest point and by its bounding disc (both
move rigidly with it), so a clear prediction is clear of the real footprint. The input wins when it stays clear
with room to spare, else the clear candidate nearest to it (and to the previous output, so that a dodge keeps its
side), else the one with the least integrated intrusion. Where the barrier filter weighs each obstacle's approach
only at this instant, the prediction sees two chasers closing from two sides and a corner the lag will carry the
robot into.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch

from reasan.errors import ReasanError
from reasan.experts.safety import Constraints, SafetyExpertCfg, farness, walkable_limits

_CLEAR_TOL_M = 1e-4


@dataclass
class PredictiveExpertCfg:
    horizon_s: float = 1.5
    step_s: float = 0.1
    robot_radius_m: float = 0.35
    static_margin_m: float = 0.1
    dynamic_margin_m: float = 0.35
    """Kept beyond the robot's radius; a chaser's margin covers its unseen turns and the loco's tracking error."""
    lag_s: float = 0.4
    """Planar velocity time constant where a caller gives none per robot."""
    yaw_lag_s: float = 0.15
    forward_m_s: tuple[float, ...] = (-1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0, 2.5)
    lateral_m_s: tuple[float, ...] = (-1.3, -0.65, 0.0, 0.65, 1.3)
    """The candidate grid (clipped into the walkable box of reasan.experts.safety.walkable_limits)."""
    input_scales: tuple[float, ...] = (1.0, 0.66, 0.33)
    """The input command itself (first) and slowed copies of it (a navigator's intent kept where it is safe)."""
    comfort_m: float = 0.3
    """Clear candidates whose least clearance is below this pay comfort_weight per metre short of it: room to
    dodge the next chaser is worth some of the input (0 = the nearest clear candidate)."""
    comfort_weight: float = 4.0
    near_yaw_rate_rad_s: float = math.inf
    """|w_z| limit within near_within_m[0] of an obstacle (the barrier expert's box), widening to the full rate at
    near_within_m[1]: a fast spin among obstacles swings the legs into them and spoils the loco's tracking."""
    num_directions: int = 16
    steer_speeds_m_s: tuple[float, ...] = (1.0, 2.5)
    """Steering candidates: run at these speeds towards num_directions fixed headings, turning the body to them."""
    turn_gain: float = 2.0
    """A steering candidate's yaw rate per radian of the velocity's bearing in the body frame, 1/s."""
    steer_for_moving_within_m: float = 2.0
    """Steering candidates only while a moving obstacle is this near (static ones never take over the yaw)."""
    continuity_weight: float = 0.5
    """Where the input must change: cost of a candidate's distance from the previous output, (m/s)^2 per (m/s)^2,
    so that a dodge keeps its side from step to step (and a student's imitation sees one side, not their mean)."""
    yaw_weight: float = 0.1
    """Cost of a yaw-rate change, (m/s)^2 per (rad/s)^2, beside the planar change."""
    box: SafetyExpertCfg = field(default_factory=SafetyExpertCfg)
    """Walkable-box limits (the barrier expert's fields)."""


def check_cfg(cfg: PredictiveExpertCfg) -> None:
    """One-line ReasanError for values the filter cannot work with."""
    for name in ("horizon_s", "step_s", "lag_s", "yaw_lag_s", "static_margin_m", "dynamic_margin_m"):
        if not getattr(cfg, name) > 0.0:
            raise ReasanError(f"predictive expert: {name}={getattr(cfg, name)} must be positive "
                              f"(e.g. --set agent.predictive.{name}=0.1)")
    if cfg.step_s > cfg.horizon_s:
        raise ReasanError(f"predictive expert: step_s={cfg.step_s} exceeds horizon_s={cfg.horizon_s}")
    if not cfg.input_scales or cfg.input_scales[0] != 1.0:
        raise ReasanError(f"predictive expert: input_scales={cfg.input_scales} must start with 1.0 (the input itself)")
    if not cfg.forward_m_s or not cfg.lateral_m_s:
        raise ReasanError("predictive expert: forward_m_s and lateral_m_s need at least one value each")
    for name in ("num_directions", "comfort_m", "comfort_weight", "continuity_weight", "yaw_weight", "turn_gain"):
        if getattr(cfg, name) < 0:
            raise ReasanError(f"predictive expert: {name}={getattr(cfg, name)} must not be negative")


def _clip_box(xy: torch.Tensor, limits: torch.Tensor) -> torch.Tensor:
    """(N, C, 2) planar commands clipped into the walkable box ``limits`` (N, >= 3) (forward, backward, lateral)."""
    vx = torch.maximum(torch.minimum(xy[..., 0], limits[:, None, 0]), -limits[:, None, 1])
    vy = torch.maximum(torch.minimum(xy[..., 1], limits[:, None, 2]), -limits[:, None, 2])
    return torch.stack([vx, vy], dim=-1)


def held_candidates(command: torch.Tensor, limits: torch.Tensor, cfg: PredictiveExpertCfg) -> torch.Tensor:
    """(N, C, 3) commands held in the body frame: the input scaled by input_scales, then the grid; clipped into
    the walkable box ``limits`` (N, 4) (forward, backward, lateral m/s, |w_z| rad/s), all with the input's yaw rate."""
    n, dev = command.shape[0], command.device
    scaled = torch.stack([command[:, :2] * s for s in cfg.input_scales], dim=1)  # (N, S, 2)
    gx, gy = torch.meshgrid(torch.tensor(cfg.forward_m_s, device=dev), torch.tensor(cfg.lateral_m_s, device=dev),
                            indexing="ij")
    grid = torch.stack([gx.flatten(), gy.flatten()], dim=-1).to(command.dtype).expand(n, -1, -1)
    xy = _clip_box(torch.cat([scaled, grid], dim=1), limits)
    wz = command[:, None, 2].clamp(-limits[:, None, 3], limits[:, None, 3]).expand(-1, xy.shape[1])
    return torch.cat([xy, wz[..., None]], dim=-1)


def steering_velocities(n: int, cfg: PredictiveExpertCfg, device, dtype=torch.float32) -> torch.Tensor:
    """(N, D x S, 2) velocities fixed in the current yaw frame (num_directions headings x steer_speeds_m_s) that a
    steering candidate runs at, turning the body towards them (``steer_command``)."""
    angle = torch.arange(cfg.num_directions, device=device, dtype=dtype) * (2.0 * math.pi / cfg.num_directions)
    unit = torch.stack([torch.cos(angle), torch.sin(angle)], dim=-1)  # (D, 2)
    speed = torch.tensor(cfg.steer_speeds_m_s, device=device, dtype=dtype)
    return (unit[:, None, :] * speed[None, :, None]).reshape(-1, 2).expand(n, -1, -1)


def steer_command(velocity: torch.Tensor, heading: torch.Tensor, limits: torch.Tensor,
                  cfg: PredictiveExpertCfg) -> torch.Tensor:
    """(N, C, 3) the body command that runs at ``velocity`` (N, C, 2), fixed in the initial yaw frame, from a body
    turned by ``heading`` (N, C): the velocity in the body frame clipped into the box, and a yaw rate of turn_gain x
    its bearing (clipped), so that the body turns to run forward, where the loco is fastest."""
    cos, sin = torch.cos(heading), torch.sin(heading)
    body = torch.stack([cos * velocity[..., 0] + sin * velocity[..., 1], -sin * velocity[..., 0] + cos * velocity[..., 1]], -1)
    wz = (cfg.turn_gain * torch.atan2(body[..., 1], body[..., 0])).clamp(-limits[:, None, 3], limits[:, None, 3])
    return torch.cat([_clip_box(body, limits), wz[..., None]], dim=-1)


def limits_with_yaw(cons: Constraints, cfg: PredictiveExpertCfg) -> torch.Tensor:
    """(N, 4) forward, backward, lateral m/s (reasan.experts.safety.walkable_limits) and the |w_z| limit, rad/s."""
    full = cfg.box.max_yaw_rate_rad_s
    near = min(cfg.near_yaw_rate_rad_s, full)
    yaw = near + farness(cons, cfg.box) * (full - near)
    return torch.cat([walkable_limits(cons, cfg.box), yaw[:, None]], dim=1)


def predicted_clearance(held: torch.Tensor, steer: torch.Tensor, limits: torch.Tensor, vel_now_b: torch.Tensor,
                        cons: Constraints, lag_s: torch.Tensor, cfg: PredictiveExpertCfg,
                        use_planes: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
    """The candidates' commands now (N, H + S, 3) and (N, H + S, T) the robot's clearance, m (distance lower bound minus radius and margin), at each of the T steps
    of the horizon: under each held command ``held`` (N, H, 3), then under each steering velocity ``steer`` (N, S, 2)
    (steer_command at every step); limits (N, 4) the box, vel_now_b (N, 3), lag_s (N,). ``use_planes`` False: the
    obstacles are points (ray hits), whose tangent lines bound nothing."""
    n, h = held.shape[:2]
    first = torch.cat([held, steer_command(steer, torch.zeros(steer.shape[:2], device=steer.device), limits, cfg)], 1)
    cands, c = first, first.shape[1]
    steps = int(round(cfg.horizon_s / cfg.step_s))
    dt = cfg.step_s
    keep_xy = torch.exp(-dt / lag_s.clamp(min=1e-3))[:, None, None]  # (N, 1, 1)
    keep_yaw = math.exp(-dt / cfg.yaw_lag_s)
    vel = vel_now_b[:, None, :3].expand(n, c, 3).clone()
    pos = torch.zeros(n, c, 2, dtype=cands.dtype, device=cands.device)
    heading = torch.zeros(n, c, dtype=cands.dtype, device=cands.device)
    dist = torch.nan_to_num(cons.distance_m, posinf=1e3).clamp(max=1e3)  # (N, M)
    normal = cons.normal_b  # footprint -> robot
    nearest = -normal * dist[..., None]  # the footprint's nearest point, robot at the origin
    centre = nearest - normal * cons.radius_m[..., None]
    margin = torch.where(cons.dynamic, cfg.dynamic_margin_m, cfg.static_margin_m) + cfg.robot_radius_m
    out = []
    for k in range(1, steps + 1):
        if k > 1 and c > h:
            cands = torch.cat([held, steer_command(steer, heading[:, h:], limits, cfg)], 1)
        vel[..., :2] = cands[..., :2] + (vel[..., :2] - cands[..., :2]) * keep_xy
        vel[..., 2] = cands[..., 2] + (vel[..., 2] - cands[..., 2]) * keep_yaw
        heading = heading + vel[..., 2] * dt
        cos, sin = torch.cos(heading), torch.sin(heading)
        pos = pos + dt * torch.stack([cos * vel[..., 0] - sin * vel[..., 1], sin * vel[..., 0] + cos * vel[..., 1]], -1)
        shift = cons.velocity_b * (k * dt)  # (N, M, 2)
        at = centre + shift
        # (N, C, M) with the components apart (no (N, C, M, 2) temporaries; sqrt of squares is faster than hypot)
        dx, dy = pos[..., 0:1] - at[:, None, :, 0], pos[..., 1:2] - at[:, None, :, 1]
        disc = (dx * dx).addcmul_(dy, dy).sqrt_() - cons.radius_m[:, None]
        if use_planes:  # n . (pos - (nearest + shift)), as one batched product
            plane = torch.bmm(pos, normal.transpose(1, 2)) - ((nearest + shift) * normal).sum(-1)[:, None, :]
            disc = torch.maximum(plane, disc)
        bound = disc - margin[:, None]  # an empty slot sits 1 km away
        out.append(bound.amin(dim=-1) if bound.shape[-1] else torch.full((n, c), 1e3, device=cands.device))
    return first, torch.stack(out, dim=-1)


def predictive_command(command: torch.Tensor, vel_now_b: torch.Tensor, cons: Constraints, cfg: PredictiveExpertCfg,
                       lag_s: torch.Tensor | float | None = None, use_planes: bool = True,
                       previous: torch.Tensor | None = None) -> torch.Tensor:
    """(N, 3) the safe command for ``command`` (N, 3) = (v_x, v_y, w_z) (module docstring), given the robot's
    velocity ``vel_now_b`` (N, 3) in its yaw frame, the obstacle constraints and each robot's planar response
    time constant ``lag_s`` (N,) or one for all (default cfg.lag_s); ``previous`` (N, 3) the last output, if known
    (continuity_weight)."""
    n = command.shape[0]
    lag = torch.as_tensor(cfg.lag_s if lag_s is None else lag_s, dtype=command.dtype, device=command.device).expand(n)
    limits = limits_with_yaw(cons, cfg)
    held = held_candidates(command, limits, cfg)
    steer = steering_velocities(n, cfg, command.device, command.dtype)
    cands, clearance = predicted_clearance(held, steer, limits, vel_now_b, cons, lag, cfg, use_planes)  # (N, C, T)
    intrusion = (-clearance).clamp(min=0.0).sum(-1) * cfg.step_s  # (N, C) m*s
    clear = intrusion <= _CLEAR_TOL_M
    deviation = (cands[..., :2] - command[:, None, :2]).square().sum(-1)
    deviation = deviation + cfg.comfort_weight * (cfg.comfort_m - clearance.amin(-1)).clamp(min=0.0)
    deviation = deviation + cfg.yaw_weight * (cands[..., 2] - command[:, None, 2]).square()
    if previous is not None and cfg.continuity_weight > 0.0:  # not for the input itself: it stays where it is clear
        deviation[:, 1:] += cfg.continuity_weight * (cands[:, 1:, :2] - previous[:, None, :2]).square().sum(-1)
    cost = torch.where(clear, deviation, 1e6 * (1.0 + intrusion) + deviation)
    chaser_near = (cons.dynamic & (cons.distance_m < cfg.steer_for_moving_within_m)).any(dim=1)
    cost[:, held.shape[1]:] = torch.where(chaser_near[:, None], cost[:, held.shape[1]:], math.inf)
    best = cost.argmin(dim=1)
    return torch.gather(cands, 1, best[:, None, None].expand(-1, 1, 3)).squeeze(1)
