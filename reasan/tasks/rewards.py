"""Reward terms as pure functions of batched tensors; each returns the unweighted value, shape (N,)."""

from __future__ import annotations

import torch


def lin_vel_z_l2(lin_vel_b: torch.Tensor) -> torch.Tensor:
    """v_z^2 of the base, body frame; lin_vel_b (N, 3)."""
    return lin_vel_b[:, 2].square()


def ang_vel_xy_l2(ang_vel_b: torch.Tensor) -> torch.Tensor:
    """w_x^2 + w_y^2 of the base, body frame; ang_vel_b (N, 3)."""
    return ang_vel_b[:, :2].square().sum(dim=1)


def flat_orientation_l2(projected_gravity: torch.Tensor) -> torch.Tensor:
    """g_x^2 + g_y^2 of gravity seen in the base frame; (N, 3)."""
    return projected_gravity[:, :2].square().sum(dim=1)


def joint_torques_l2(torque_nm: torch.Tensor) -> torch.Tensor:
    """sum tau^2 over joints; (N, J)."""
    return torque_nm.square().sum(dim=1)


def power(torque_nm: torch.Tensor, joint_vel_rad_s: torch.Tensor) -> torch.Tensor:
    """sum |tau| * |qd| over joints."""
    return (torque_nm.abs() * joint_vel_rad_s.abs()).sum(dim=1)


def action_rate_l2(action: torch.Tensor, prev_action: torch.Tensor) -> torch.Tensor:
    """||a_t - a_{t-1}||^2."""
    return (action - prev_action).square().sum(dim=1)


def joint_pos_limits(joint_pos_rad: torch.Tensor, soft_limits_rad: torch.Tensor) -> torch.Tensor:
    """Sum of how far each joint is outside its soft limits; soft_limits_rad (J, 2)."""
    below = (soft_limits_rad[:, 0] - joint_pos_rad).clamp(min=0.0)
    above = (joint_pos_rad - soft_limits_rad[:, 1]).clamp(min=0.0)
    return (below + above).sum(dim=1)


def joint_vel_limits(joint_vel_rad_s: torch.Tensor, limit_rad_s: float) -> torch.Tensor:
    """sum (qd - limit)_+, positive side only (as the release)."""
    return (joint_vel_rad_s - limit_rad_s).clamp(min=0.0).sum(dim=1)


def track_lin_vel_xy_exp(command: torch.Tensor, lin_vel_b: torch.Tensor, sharpness: float) -> torch.Tensor:
    """exp(-sharpness * ||c_xy - v_xy||^2); command (N, 3) = (v_x, v_y, w_z)."""
    return torch.exp(-sharpness * (command[:, :2] - lin_vel_b[:, :2]).square().sum(dim=1))


def track_ang_vel_z_exp(command: torch.Tensor, ang_vel_b: torch.Tensor, sharpness: float) -> torch.Tensor:
    """exp(-sharpness * (c_wz - w_z)^2)."""
    return torch.exp(-sharpness * (command[:, 2] - ang_vel_b[:, 2]).square())


def joint_deviation_l2(joint_pos_rad: torch.Tensor, default_pos_rad: torch.Tensor) -> torch.Tensor:
    """sum (q - q0)^2."""
    return (joint_pos_rad - default_pos_rad).square().sum(dim=1)


def trot(foot_contact: torch.Tensor, command: torch.Tensor, min_command: float) -> torch.Tensor:
    """1 when exactly one diagonal pair (FL+RR or FR+RL) is in contact; 0 for near-zero commands.

    foot_contact (N, 4) bool in FL, FR, RL, RR order.
    """
    fl, fr, rl, rr = foot_contact.unbind(dim=1)
    diagonal = (fl & rr & ~fr & ~rl) | (fr & rl & ~fl & ~rr)
    return diagonal.float() * (torch.linalg.vector_norm(command, dim=1) >= min_command).float()


def stand_still(foot_contact: torch.Tensor, command: torch.Tensor, max_command: float) -> torch.Tensor:
    """1 when the command is (near) zero but not all four feet are on the ground."""
    still = torch.linalg.vector_norm(command, dim=1) < max_command
    return (still & ~foot_contact.all(dim=1)).float()


def feet_slip(foot_vel_w: torch.Tensor, foot_contact: torch.Tensor, moving: torch.Tensor) -> torch.Tensor:
    """sum over feet in contact of ||v_foot,xy||^2, for envs with a nonzero command.

    foot_vel_w (N, 4, 3); foot_contact (N, 4) bool; moving (N,) bool.
    """
    slip = (foot_vel_w[..., :2].square().sum(dim=-1) * foot_contact.float()).sum(dim=1)
    return slip * moving.float()


def feet_clearance(foot_pos_w: torch.Tensor, foot_vel_w: torch.Tensor, target_height_m: float) -> torch.Tensor:
    """sum over feet of |z_foot - target| * sqrt(||v_foot,xy||): swinging feet should be at the target height."""
    speed = torch.linalg.vector_norm(foot_vel_w[..., :2], dim=-1)
    return ((foot_pos_w[..., 2] - target_height_m).abs() * speed.sqrt()).sum(dim=1)


def feet_height(peak_swing_height_m: torch.Tensor, first_contact: torch.Tensor, target_height_m: float,
                moving: torch.Tensor) -> torch.Tensor:
    """max over feet touching down this step of (peak swing height / target - 1)^2; (N, 4) inputs."""
    error = (peak_swing_height_m / target_height_m - 1.0).square() * first_contact.float()
    return error.max(dim=1).values * moving.float()


def feet_air_time(last_air_time_s: torch.Tensor, first_contact: torch.Tensor, threshold_s: float,
                  moving: torch.Tensor) -> torch.Tensor:
    """sum over feet touching down of (last air time - threshold): rewards steps longer than the threshold."""
    return ((last_air_time_s - threshold_s) * first_contact.float()).sum(dim=1) * moving.float()


# -- shield / navigation ---------------------------------------------------------------------------------


def action_smoothness_l2(action: torch.Tensor, prev_action: torch.Tensor, prev_prev_action: torch.Tensor) -> torch.Tensor:
    """||a_t - 2 a_{t-1} + a_{t-2}||^2."""
    return (action - 2.0 * prev_action + prev_prev_action).square().sum(dim=1)


def command_limits(action: torch.Tensor, limits: torch.Tensor) -> torch.Tensor:
    """sum_i ((|a_i| - L_i)_+)^2: a velocity command (N, 3) beyond what the loco policy accepts (L (3,))."""
    return (action.abs() - limits).clamp(min=0.0).square().sum(dim=1)


def time_to_collision(distance_m: torch.Tensor, hit_dynamic: torch.Tensor, obstacle_vel_xy_b: torch.Tensor,
                      ray_dirs_b: torch.Tensor, base_vel_xy_b: torch.Tensor, max_s: float = 3.0) -> torch.Tensor:
    """Per-ray time to collision (N, R), s, clipped to max_s (the release's rule).

    distance_m (N, R) hit distance clipped to the ray range (a miss reads as the range); hit_dynamic (N, R) bool:
    the ray hit a moving obstacle, whose velocity obstacle_vel_xy_b (N, R, 2) counts against the robot's;
    ray_dirs_b (R, 2) unit ray directions; base_vel_xy_b (N, 2). Closing speed <= 0 -> max_s. Frames: yaw frame.
    """
    own = base_vel_xy_b @ ray_dirs_b.T  # (N, R)
    other = (obstacle_vel_xy_b * ray_dirs_b).sum(dim=-1) * hit_dynamic
    closing = (own - other).clamp(min=0.0)
    return (distance_m / (closing + 1e-6)).clamp(max=max_s)


def ttc_along(ttc_s: torch.Tensor, ray_dirs_b: torch.Tensor, direction_xy: torch.Tensor,
              temperature: float = 1e-4) -> torch.Tensor:
    """Time to collision (N,) along direction_xy (N, 2) (not normalised): softmax over rays of (w . u_i) / T
    weighting ttc_s (N, R), i.e. essentially the ray best aligned with w."""
    weights = torch.softmax((direction_xy @ ray_dirs_b.T) / temperature, dim=1)
    return (weights * ttc_s).sum(dim=1)


def bad_vel_move(ttc_command_s: torch.Tensor, command_xy: torch.Tensor, base_vel_xy: torch.Tensor,
                 free_ttc_s: float = 2.0, moving: float = 0.2, opposed_cos: float = -0.25) -> torch.Tensor:
    """Over-reaction: the command is safe (ttc along it > free_ttc_s) and nonzero, yet the robot moves against it."""
    unit = lambda v: v / v.norm(dim=1, keepdim=True).clamp(min=1e-6)  # noqa: E731
    against = (unit(base_vel_xy) * unit(command_xy)).sum(dim=1) < opposed_cos
    return ((ttc_command_s > free_ttc_s) & (command_xy.norm(dim=1) >= moving) & against).float()


def bad_vel_still(min_ttc_s: torch.Tensor, command_xy: torch.Tensor, base_vel_xy: torch.Tensor,
                  free_ttc_s: float = 2.5, moving: float = 0.2) -> torch.Tensor:
    """Over-reaction: the robot moves although it was told to stand and nothing threatens it."""
    return ((base_vel_xy.norm(dim=1) > moving) & (command_xy.norm(dim=1) < moving) & (min_ttc_s > free_ttc_s)).float()


def heuristic_avoidance_velocity(command_xy: torch.Tensor, distance_m: torch.Tensor, ray_dirs_b: torch.Tensor,
                                 influence_m: float = 1.0, gain_m_s: float = 1.5) -> torch.Tensor:
    """REA-heu reference (after wang2025omni): the command plus a repulsion away from every ray closer than
    influence_m, growing linearly as the obstacle nears; distance_m (N, R), returns (N, 2) m/s, yaw frame."""
    push = ((influence_m - distance_m) / influence_m).clamp(min=0.0)  # (N, R) in [0, 1]
    repulsion = -(push[..., None] * ray_dirs_b).sum(dim=1) / push.sum(dim=1, keepdim=True).clamp(min=1.0)
    return command_xy + gain_m_s * repulsion
