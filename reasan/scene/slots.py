"""Obstacle slots of a scene layout as batched geometry: footprint distances, nearest slots, slot selection."""

from __future__ import annotations

import math

import torch

from reasan.scene.layouts import BOX, ObstacleLayout


def obstacle_gaps(layout: ObstacleLayout, xy: torch.Tensor) -> torch.Tensor:
    """(N, K) distance, m, from points xy (N, 2) to each slot's footprint (negative inside; inf if unused)."""
    d = xy[:, None, :] - layout.center_xy_m
    c, s = torch.cos(layout.yaw_rad), torch.sin(layout.yaw_rad)
    hx, hy = layout.half_extent_m[..., 0], layout.half_extent_m[..., 1]
    qx = (c * d[..., 0] + s * d[..., 1]).abs() - hx
    qy = (-s * d[..., 0] + c * d[..., 1]).abs() - hy
    box = torch.hypot(qx.clamp(min=0), qy.clamp(min=0)) + torch.maximum(qx, qy).clamp(max=0)
    cyl = d.norm(dim=-1) - hx
    gap = torch.where(layout.kind == BOX, box, cyl)
    return torch.where(layout.active, gap, torch.full_like(gap, math.inf))


def take_rows(t: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """t (N, K, ...) rows idx (N, k) -> (N, k, ...)."""
    view = idx.view(*idx.shape, *([1] * (t.ndim - 2))).expand(*idx.shape, *t.shape[2:])
    return torch.gather(t, 1, view)


def take_slots(layout: ObstacleLayout, idx: torch.Tensor) -> ObstacleLayout:
    """The slots idx (N, k) of each world as a k-slot layout."""
    return ObstacleLayout(*(take_rows(getattr(layout, f), idx) for f in
                            ("kind", "center_xy_m", "half_extent_m", "yaw_rad", "height_m", "dynamic")))


def nearest_obstacles(layout: ObstacleLayout, xy: torch.Tensor, k: int) -> torch.Tensor:
    """Slot indices (N, k) of each world's k obstacles with the nearest bounding circle to xy (N, 2)."""
    k = min(k, layout.max_obstacles)
    half = layout.half_extent_m
    radius = torch.where(layout.kind == 1, half.norm(dim=-1), half[..., 0])
    gap = (layout.center_xy_m - xy[:, None, :]).norm(dim=-1) - radius
    gap = torch.where(layout.active, gap, torch.full_like(gap, math.inf))
    return gap.topk(k, dim=1, largest=False).indices
