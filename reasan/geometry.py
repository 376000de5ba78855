"""Quaternion and frame helpers (pure torch; quaternions wxyz, batched over the leading dims)."""

from __future__ import annotations

import math

import torch


def quat_rotate_inverse(quat_wxyz: torch.Tensor, vec: torch.Tensor) -> torch.Tensor:
    """Rotate world vectors (..., 3) into the frame of quat (..., 4): R^T v."""
    w, xyz = quat_wxyz[..., :1], quat_wxyz[..., 1:]
    t = 2.0 * torch.cross(xyz, vec, dim=-1)
    return vec - w * t + torch.cross(xyz, t, dim=-1)


def quat_rotate(quat_wxyz: torch.Tensor, vec: torch.Tensor) -> torch.Tensor:
    """Rotate body vectors (..., 3) into the world frame: R v."""
    w, xyz = quat_wxyz[..., :1], quat_wxyz[..., 1:]
    t = 2.0 * torch.cross(xyz, vec, dim=-1)
    return vec + w * t + torch.cross(xyz, t, dim=-1)


def yaw_from_quat(quat_wxyz: torch.Tensor) -> torch.Tensor:
    """Heading angle about world z, rad, shape (...)."""
    w, x, y, z = quat_wxyz.unbind(-1)
    return torch.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quat_from_yaw(yaw_rad: torch.Tensor) -> torch.Tensor:
    """Quaternion (..., 4) of a rotation by yaw about world z."""
    half = 0.5 * yaw_rad
    zero = torch.zeros_like(half)
    return torch.stack([torch.cos(half), zero, zero, torch.sin(half)], dim=-1)


def wrap_to_pi(angle_rad: torch.Tensor) -> torch.Tensor:
    return torch.remainder(angle_rad + math.pi, 2.0 * math.pi) - math.pi
