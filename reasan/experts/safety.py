"""Privileged safety expert: the safe command nearest to an input command, from the simulator's ground truth.

A control-barrier-function filter over the planar velocity u = (v_x, v_y) in the robot's yaw frame. Each nearby
obstacle i gives a barrier h_i = d_i - robot radius - margin_i, with d_i the distance from the base centre to its
footprint and n_i the unit normal from the footprint towards the robot. The loco policy follows a command with a
first-order lag of time constant tau (its fitted response, ``models/loco/response.json``), so over the barrier's
horizon T = 1 / alpha the robot moves at the mean velocity v_bar = (1 - beta) u + beta v_now, with
beta = (tau / T)(1 - exp(-T / tau)). The condition dh/dt = n_i . (v_bar - v_obs_i) >= -alpha h_i is then linear in u:

    n_i . u >= b_i = (n_i . v_obs_i - alpha h_i - beta n_i . v_now) / (1 - beta)

plus the box of commands the loco can walk. The QP min |u - u_cmd|^2 over these half-planes is solved exactly and
batched: in 2-D its optimum is the input itself, its projection onto one constraint line, or a vertex of two, so
every candidate is tried and the nearest feasible one wins. Where none is feasible (a squeeze), the candidate with
the least largest violation wins (the slack). The yaw rate is kept, or turned towards the escape direction while
the filter bends the command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pathlib import Path

import torch

from reasan.errors import ReasanError
from reasan.interface import LOCO_COMMAND_LIMITS
from reasan.sim.kinematic import ResponseModel

MOVING_RULES = ("barrier", "velocity_obstacle")
_FEASIBLE_TOL = 1e-4
_INFEASIBLE_COST = 1e6


@dataclass
class SafetyExpertCfg:
    alpha: float = 1.0
    """Barrier decay rate, 1/s (the horizon T = 1 / alpha)."""
    static_margin_m: float = 0.15
    dynamic_margin_m: float = 1.0
    """Kept beyond the robot's radius; a moving obstacle's margin covers its unseen turns."""
    robot_radius_m: float = 0.35
    """Half the Go2's length with its feet: the base centre's clearance that keeps the body off an obstacle."""
    lag_s: float = 0.7
    """Time constant of the loco's velocity response, s, where a caller gives none per robot
    (lag_from_response reads it off a fitted response model's file)."""
    moving_rule: str = "barrier"
    """How a moving obstacle constrains u: "barrier" (as a static one, with its velocity) or "velocity_obstacle"
    (the robot's velocity relative to it stays out of its collision cone over ``horizon_s``: it steps out of a
    straight path instead of backing along it)."""
    horizon_s: float = 2.0
    """Velocity-obstacle time horizon: collisions later than this are not avoided yet."""
    num_constraints: int = 8
    """Nearest obstacles per world that enter the QP."""
    max_forward_m_s: float = 2.5
    max_backward_m_s: float = 1.5
    max_lateral_m_s: float = 1.3
    """The box of commands the loco walks reliably (lateral commands beyond it trip its legs)."""
    near_max_backward_m_s: float = 1.0
    near_max_lateral_m_s: float = 1.0
    """The box near obstacles, where a stumble is a collision: the loco is more precise at lower speeds."""
    near_within_m: tuple[float, float] = (1.5, 2.5)
    """Nearest footprint distances between which the box widens from the near limits to the full ones."""
    max_yaw_rate_rad_s: float = LOCO_COMMAND_LIMITS[2]
    turn_gain: float = 1.0
    """w_z = turn_gain x heading of the safe velocity while the filter bends the command; 0 keeps the input's."""
    turn_for_moving_within_m: float = 2.0
    """Turn towards the escape only while a moving obstacle is this near (static ones never override the yaw)."""
    turn_below_rad: float = 0.5 * math.pi
    """Turn only towards escape headings within this angle of the front (the loco turns too slowly to about-face)."""
    bend_threshold_m_s: float = 0.2


def check_cfg(cfg: SafetyExpertCfg) -> None:
    """One-line ReasanError for values the filter cannot work with."""
    if cfg.moving_rule not in MOVING_RULES:
        raise ReasanError(f"safety expert: moving_rule={cfg.moving_rule!r}; valid: {', '.join(MOVING_RULES)}")
    for name in ("alpha", "static_margin_m", "dynamic_margin_m", "lag_s", "horizon_s"):
        value = getattr(cfg, name)
        if not value > 0.0:
            raise ReasanError(f"safety expert: {name}={value} must be positive (e.g. --set agent.expert.{name}=1.0)")
    if cfg.num_constraints < 1:
        raise ReasanError(f"safety expert: num_constraints={cfg.num_constraints} must be at least 1")
    for name in ("max_forward_m_s", "max_backward_m_s", "max_lateral_m_s", "max_yaw_rate_rad_s", "robot_radius_m",
                 "near_max_backward_m_s", "near_max_lateral_m_s"):
        if getattr(cfg, name) < 0.0:
            raise ReasanError(f"safety expert: {name}={getattr(cfg, name)} must not be negative")


def lag_from_response(response_file: Path) -> float:
    """The loco's planar time constant, s: dt / rate averaged over v_x and v_y of the fitted response model in
    ``response_file`` (reasan.sim.kinematic.ResponseModel); SafetyExpertCfg's default where there is none."""
    if not Path(response_file).is_file():
        return SafetyExpertCfg.lag_s
    response = ResponseModel.load(response_file)
    rates = response.rate[:2]
    return float(sum(response.dt_s / max(r, 1e-3) for r in rates) / len(rates))


@dataclass
class Constraints:
    """The M nearest obstacles of N worlds, in each robot's yaw frame.

      normal_b    (N, M, 2)  unit vector from the footprint's nearest point towards the base centre
      distance_m  (N, M)     base centre to footprint, m (negative inside; +inf for an empty slot)
      velocity_b  (N, M, 2)  obstacle velocity, m/s
      dynamic     (N, M)     bool: a moving obstacle (the larger margin)
      radius_m    (N, M)     the obstacle's own radius (a box's half diagonal; 0 for a ray hit), m
    """

    normal_b: torch.Tensor
    distance_m: torch.Tensor
    velocity_b: torch.Tensor
    dynamic: torch.Tensor
    radius_m: torch.Tensor


def _rotate(xy: torch.Tensor, angle_rad: torch.Tensor) -> torch.Tensor:
    """Rotate (..., 2) vectors by angle (...) counter-clockwise."""
    c, s = torch.cos(angle_rad), torch.sin(angle_rad)
    return torch.stack([c * xy[..., 0] - s * xy[..., 1], s * xy[..., 0] + c * xy[..., 1]], dim=-1)


def footprint_constraints(robot_xy_w: torch.Tensor, robot_yaw_rad: torch.Tensor, kind: torch.Tensor,
                          center_xy_m: torch.Tensor, half_extent_m: torch.Tensor, obstacle_yaw_rad: torch.Tensor,
                          velocity_xy_w: torch.Tensor, dynamic: torch.Tensor, num_nearest: int) -> Constraints:
    """Constraints from obstacle footprints (ObstacleLayout fields: kind 0 cylinder, 1 box, -1 empty).

    robot_xy_w (N, 2), robot_yaw_rad (N,); obstacles (N, K, ...) as ObstacleLayout; velocity_xy_w (N, K, 2)."""
    rel = robot_xy_w[:, None, :] - center_xy_m  # (N, K, 2) obstacle centre -> robot
    # cylinders: radial
    rel_norm = rel.norm(dim=-1)
    radial = torch.where(rel_norm[..., None] > 1e-6, rel / rel_norm.clamp(min=1e-6)[..., None], torch.tensor([1.0, 0.0]).to(rel))
    cyl_dist = rel_norm - half_extent_m[..., 0]
    # boxes: in the box's own frame
    local = _rotate(rel, -obstacle_yaw_rad)
    nearest = torch.maximum(torch.minimum(local, half_extent_m), -half_extent_m)
    out = local - nearest
    out_norm = out.norm(dim=-1)
    inside = out_norm < 1e-9
    pen = half_extent_m - local.abs()  # (N, K, 2) depth to each pair of faces when inside
    axis_y = pen[..., 1] < pen[..., 0]
    sign = torch.where(torch.where(axis_y, local[..., 1], local[..., 0]) >= 0, 1.0, -1.0)
    face_normal = torch.stack([torch.where(axis_y, 0.0, sign), torch.where(axis_y, sign, 0.0)], dim=-1)
    box_normal_local = torch.where(inside[..., None], face_normal, out / out_norm.clamp(min=1e-9)[..., None])
    box_dist = torch.where(inside, -pen.amin(dim=-1), out_norm)
    box_normal = _rotate(box_normal_local, obstacle_yaw_rad)
    is_box = kind == 1
    normal_w = torch.where(is_box[..., None], box_normal, radial)
    dist = torch.where(is_box, box_dist, cyl_dist)
    dist = torch.where(kind >= 0, dist, torch.full_like(dist, math.inf))
    m = min(num_nearest, dist.shape[1])
    dist_m, idx = torch.topk(dist, m, dim=1, largest=False)
    take = lambda t: torch.gather(t, 1, idx[..., None].expand(-1, -1, t.shape[-1]))  # noqa: E731
    yaw = -robot_yaw_rad[:, None]
    radius = torch.where(is_box, half_extent_m.norm(dim=-1), half_extent_m[..., 0])
    return Constraints(normal_b=_rotate(take(normal_w), yaw), distance_m=dist_m,
                       velocity_b=_rotate(take(velocity_xy_w), yaw), dynamic=torch.gather(dynamic, 1, idx),
                       radius_m=torch.gather(radius, 1, idx))


def lag_weight(lag_s: torch.Tensor, alpha: float) -> torch.Tensor:
    """beta: the weight of the current velocity in the mean velocity over the horizon 1 / alpha (module docstring)."""
    horizon = 1.0 / alpha
    lag = lag_s.clamp(min=1e-3)
    return (lag / horizon * (1.0 - torch.exp(-horizon / lag))).clamp(max=0.95)


def barrier_halfplanes(cons: Constraints, vel_now_b: torch.Tensor, lag_s: torch.Tensor,
                       cfg: SafetyExpertCfg) -> tuple[torch.Tensor, torch.Tensor]:
    """(normals (N, M, 2), bounds (N, M)): n . u >= b for each obstacle (module docstring), lag_s (N,) each robot's
    response time constant; empty slots give b = -inf."""
    margin = torch.where(cons.dynamic, cfg.dynamic_margin_m, cfg.static_margin_m)
    h = cons.distance_m - cfg.robot_radius_m - margin
    beta = lag_weight(lag_s, cfg.alpha)[:, None]
    n = cons.normal_b
    along_obstacle = (n * cons.velocity_b).sum(-1)
    along_now = (n * vel_now_b[:, None, :2]).sum(-1)
    bound = (along_obstacle - cfg.alpha * h - beta * along_now) / (1.0 - beta)
    if cfg.moving_rule == "velocity_obstacle":
        vo_n, vo_point = velocity_obstacle_lines(cons, vel_now_b[:, :2], cfg)
        vo_bound = ((vo_n * vo_point).sum(-1) - beta * (vo_n * vel_now_b[:, None, :2]).sum(-1)) / (1.0 - beta)
        n = torch.where(cons.dynamic[..., None], vo_n, n)
        bound = torch.where(cons.dynamic, vo_bound, bound)
    bound = torch.where(torch.isfinite(cons.distance_m), bound, torch.full_like(bound, -math.inf))
    return n, bound


def velocity_obstacle_lines(cons: Constraints, vel_now_b: torch.Tensor, cfg: SafetyExpertCfg,
                            dt_s: float = 0.02) -> tuple[torch.Tensor, torch.Tensor]:
    """Per obstacle, the half-plane n . u >= n . point (normals (N, M, 2) unit, points (N, M, 2)) outside its
    velocity obstacle truncated at horizon_s, linearised at the current velocity, the robot taking all of the
    avoidance (optimal reciprocal collision avoidance with an obstacle that does not yield). The obstacle is the
    disc of its own radius whose nearest point is the footprint's."""
    n = cons.normal_b
    dist = torch.nan_to_num(cons.distance_m, posinf=1e3).clamp(max=1e3)
    rel = -n * (dist + cons.radius_m)[..., None]  # robot -> obstacle centre
    radius = cons.radius_m + cfg.robot_radius_m + cfg.dynamic_margin_m
    w = vel_now_b[:, None, :] - cons.velocity_b  # robot relative to the obstacle
    dist_sq = rel.square().sum(-1)
    cross = lambda a, b: a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]  # noqa: E731
    inv_t = 1.0 / cfg.horizon_s
    # outside: nearest boundary point is on the cut-off circle or on one of the two legs
    wc = w - inv_t * rel
    wc_len = wc.norm(dim=-1).clamp(min=1e-9)
    on_circle = ((wc * rel).sum(-1) < 0) & ((wc * rel).sum(-1).square() > radius.square() * wc_len.square())
    unit_c = wc / wc_len[..., None]
    circle_dir = torch.stack([unit_c[..., 1], -unit_c[..., 0]], dim=-1)
    circle_u = (radius * inv_t - wc_len)[..., None] * unit_c
    leg = (dist_sq - radius.square()).clamp(min=0.0).sqrt()
    left = cross(rel, wc) > 0
    left_dir = torch.stack([rel[..., 0] * leg - rel[..., 1] * radius, rel[..., 0] * radius + rel[..., 1] * leg], -1)
    right_dir = -torch.stack([rel[..., 0] * leg + rel[..., 1] * radius, -rel[..., 0] * radius + rel[..., 1] * leg], -1)
    leg_dir = torch.where(left[..., None], left_dir, right_dir) / dist_sq.clamp(min=1e-9)[..., None]
    leg_u = (w * leg_dir).sum(-1, keepdim=True) * leg_dir - w
    direction = torch.where(on_circle[..., None], circle_dir, leg_dir)
    u_vec = torch.where(on_circle[..., None], circle_u, leg_u)
    # already inside the inflated disc: leave it within one step
    inside = dist_sq <= radius.square()
    wi = w - rel / dt_s
    wi_len = wi.norm(dim=-1).clamp(min=1e-9)
    unit_i = wi / wi_len[..., None]
    direction = torch.where(inside[..., None], torch.stack([unit_i[..., 1], -unit_i[..., 0]], -1), direction)
    u_vec = torch.where(inside[..., None], (radius / dt_s - wi_len)[..., None] * unit_i, u_vec)
    normal = torch.stack([-direction[..., 1], direction[..., 0]], dim=-1)  # the allowed side is the line's left
    normal = normal / normal.norm(dim=-1, keepdim=True).clamp(min=1e-9)
    return normal, vel_now_b[:, None, :] + u_vec


def farness(cons: Constraints, cfg: SafetyExpertCfg) -> torch.Tensor:
    """(N,) 0 within near_within_m[0] of the nearest obstacle, 1 beyond near_within_m[1], linear between: where
    each world's limits stand between their near and full values (no jump to imitate)."""
    nearest = cons.distance_m.amin(dim=1) if cons.distance_m.shape[1] else torch.full(cons.distance_m.shape[:1], math.inf)
    lo, hi = cfg.near_within_m
    return ((torch.nan_to_num(nearest, posinf=1e3) - lo) / max(hi - lo, 1e-6)).clamp(0.0, 1.0)


def walkable_limits(cons: Constraints, cfg: SafetyExpertCfg) -> torch.Tensor:
    """(N, 3) the box of commands (forward, backward, lateral m/s) per world: the near limits within
    near_within_m[0] of an obstacle, the full ones beyond near_within_m[1], linear between (farness)."""
    far = farness(cons, cfg)
    backward = cfg.near_max_backward_m_s + far * (cfg.max_backward_m_s - cfg.near_max_backward_m_s)
    lateral = cfg.near_max_lateral_m_s + far * (cfg.max_lateral_m_s - cfg.near_max_lateral_m_s)
    return torch.stack([torch.full_like(far, cfg.max_forward_m_s), backward, lateral], dim=1)


def box_halfplanes(limits: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The walkable box (N, 3) (forward, backward, lateral m/s) as four half-planes (N, 4, 2), (N, 4)."""
    normals = torch.tensor([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]], device=limits.device)
    bounds = -torch.stack([limits[:, 0], limits[:, 1], limits[:, 2], limits[:, 2]], dim=1)
    return normals.expand(limits.shape[0], -1, -1), bounds


def nearest_feasible(target: torch.Tensor, normals: torch.Tensor, bounds: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """min |u - target|^2 s.t. normals . u >= bounds, exactly, batched: target (N, 2), normals (N, C, 2) unit,
    bounds (N, C) (-inf = no constraint). Returns u (N, 2) and feasible (N,) bool (False: least largest violation)."""
    bounds_f = bounds.clamp(min=-1e6)  # -inf would give nan in the vertex algebra
    gap = bounds_f - (normals * target[:, None, :]).sum(-1)
    on_line = target[:, None, :] + gap[..., None] * normals  # (N, C, 2)
    c = normals.shape[1]
    i, j = torch.triu_indices(c, c, offset=1, device=target.device)
    ni, nj, bi, bj = normals[:, i], normals[:, j], bounds_f[:, i], bounds_f[:, j]
    det = ni[..., 0] * nj[..., 1] - ni[..., 1] * nj[..., 0]
    ok = det.abs() > 1e-6
    safe_det = torch.where(ok, det, torch.ones_like(det))
    vertex = torch.stack([(bi * nj[..., 1] - bj * ni[..., 1]) / safe_det,
                          (ni[..., 0] * bj - nj[..., 0] * bi) / safe_det], dim=-1)
    vertex = torch.where(ok[..., None], vertex, target[:, None, :])
    cand = torch.cat([target[:, None, :], on_line, vertex], dim=1)  # (N, P, 2)
    violation = (bounds_f[:, None, :] - torch.einsum("npk,nck->npc", cand, normals)).clamp(min=0.0).amax(-1)
    feasible = violation <= _FEASIBLE_TOL
    dist2 = (cand - target[:, None, :]).square().sum(-1)
    cost = torch.where(feasible, dist2, _INFEASIBLE_COST * (1.0 + violation) + dist2)
    best = cost.argmin(dim=1)
    u = torch.gather(cand, 1, best[:, None, None].expand(-1, 1, 2)).squeeze(1)
    ok = torch.gather(feasible, 1, best[:, None]).squeeze(1)
    if not bool(ok.all()):
        u = torch.where(ok[:, None], u, least_squares_slack(target, normals, bounds_f, u))
    return u, ok


def least_squares_slack(target: torch.Tensor, normals: torch.Tensor, bounds: torch.Tensor, start: torch.Tensor,
                        iterations: int = 8, pull: float = 1e-3) -> torch.Tensor:
    """Where no command satisfies every half-plane: the u (N, 2) minimising the squared violations (+ a weak pull
    to the target), by active-set Gauss-Newton steps from ``start``; e.g. the midpoint between two opposite pushes."""
    u = start
    eye = torch.eye(2, device=target.device, dtype=target.dtype)
    for _ in range(iterations):
        active = ((bounds - (normals * u[:, None, :]).sum(-1)) > 0.0).to(target.dtype)[..., None]  # (N, C, 1)
        a = torch.einsum("nci,ncj->nij", normals * active, normals) + pull * eye
        rhs = (normals * active * bounds[..., None]).sum(1) + pull * target
        u = torch.linalg.solve(a, rhs)
    return u


def safe_command(command: torch.Tensor, vel_now_b: torch.Tensor, cons: Constraints, cfg: SafetyExpertCfg,
                 lag_s: torch.Tensor | float | None = None) -> torch.Tensor:
    """(N, 3) the safe command nearest to ``command`` (N, 3) = (v_x, v_y, w_z), given the robot's velocity
    ``vel_now_b`` (N, >= 2) in its yaw frame, the obstacle constraints and each robot's response time constant
    ``lag_s`` (N,) or one for all (default cfg.lag_s)."""
    n = command.shape[0]
    lag = torch.as_tensor(cfg.lag_s if lag_s is None else lag_s, dtype=command.dtype, device=command.device)
    normals, bounds = barrier_halfplanes(cons, vel_now_b, lag.expand(n), cfg)
    limits = walkable_limits(cons, cfg)
    box_n, box_b = box_halfplanes(limits)
    u, _ = nearest_feasible(command[:, :2], torch.cat([normals, box_n], 1), torch.cat([bounds, box_b], 1))
    # the box is hard: a squeeze's slack may lean out of it, the loco may not
    clip = lambda v: torch.stack([torch.maximum(torch.minimum(v[:, 0], limits[:, 0]), -limits[:, 1]),  # noqa: E731
                                  torch.maximum(torch.minimum(v[:, 1], limits[:, 2]), -limits[:, 2])], dim=1)
    u = clip(u)
    heading = torch.atan2(u[:, 1], u[:, 0])
    walkable = clip(command[:, :2])
    bent = (u - walkable).norm(dim=1) > cfg.bend_threshold_m_s  # bent by an obstacle, not by the box
    # only a chaser is worth turning for: along walls the input's own yaw (a navigator's turn at a corner) stays
    chaser_near = (cons.dynamic & (cons.distance_m < cfg.turn_for_moving_within_m)).any(dim=1)
    turn = bent & chaser_near & (heading.abs() < cfg.turn_below_rad) & (u.norm(dim=1) > cfg.bend_threshold_m_s) \
        & (cfg.turn_gain > 0)
    wz = torch.where(turn, cfg.turn_gain * heading, command[:, 2]).clamp(-cfg.max_yaw_rate_rad_s, cfg.max_yaw_rate_rad_s)
    return torch.cat([u, wz[:, None]], dim=1)
