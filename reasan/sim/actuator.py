"""Explicit PD actuation of the Go2 with a DC-motor torque-speed curve (pure functions).

All tensors are batched over worlds: shape (num_worlds, num_joints) unless stated.
"""

from __future__ import annotations

import torch


def pd_torque(
    q_target: torch.Tensor, q: torch.Tensor, qd: torch.Tensor,
    kp: torch.Tensor, kd: torch.Tensor, strength: torch.Tensor,
) -> torch.Tensor:
    """tau = strength * (kp * (q* - q) - kd * qd), N*m; the velocity target is zero."""
    return strength * (kp * (q_target - q) - kd * qd)


def dc_motor_clip(tau: torch.Tensor, qd: torch.Tensor, torque_limit_nm: float, velocity_limit_rad_s: float) -> torch.Tensor:
    """Clip torque to the DC-motor envelope.

    tau_max(qd) = min(L * (1 - qd / V), L), tau_min(qd) = max(L * (-1 - qd / V), -L), with the joint speed
    first clamped to +-2V (as IsaacLab's DCMotor), L the stall torque and V the no-load speed.
    """
    qd = qd.clamp(-2.0 * velocity_limit_rad_s, 2.0 * velocity_limit_rad_s)
    upper = (torque_limit_nm * (1.0 - qd / velocity_limit_rad_s)).clamp(max=torque_limit_nm)
    lower = (torque_limit_nm * (-1.0 - qd / velocity_limit_rad_s)).clamp(min=-torque_limit_nm)
    return torch.maximum(torch.minimum(tau, upper), lower)


def smooth_action(action: torch.Tensor, prev_action: torch.Tensor, alpha: float) -> torch.Tensor:
    """a_s = alpha * a_t + (1 - alpha) * a_{t-1} (raw previous action)."""
    return alpha * action + (1.0 - alpha) * prev_action


def joint_targets(smoothed_action: torch.Tensor, default_pos_rad: torch.Tensor, scales: torch.Tensor) -> torch.Tensor:
    """q* = q0 + scale * a_s, rad; scales (num_joints,) already include the hip factor."""
    return default_pos_rad + scales * smoothed_action
