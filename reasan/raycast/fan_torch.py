"""The horizontal ray fan from one origin per world in pure torch (the policies' training rays).

With a single origin the layers share their xy start and direction, so each ray-obstacle footprint hit is
solved once in 2-D and only the height check differs per layer: about 3x less work than the general warp
kernel of reasan.raycast.fan, vectorised by torch on CPU threads or CUDA, and usable without warp-lang.
Same conventions and outputs as ``cast_fan`` with ``reference_w`` at the base origin.
"""

from __future__ import annotations

import torch

from reasan.interface import NUM_RAYS
from reasan.raycast.fan import LAYER_HEIGHTS_M, MISS_DISTANCE_M, FanHits, fan_angles_rad

_BIG = 1.0e30


def _footprint_hits(ox, oy, dx, dy, kind, cx, cy, hx, hy, yaw) -> torch.Tensor:
    """Entry distance along each ray (N, R, K) of the 2-D footprint (the first boundary crossing; the exit
    when the ray starts inside), _BIG on a miss. Ray start (N, 1, 1), directions (1 or N, R, 1), obstacles (N, 1, K)."""
    px, py = ox - cx, oy - cy  # (N, 1, K)
    # cylinder: |p + t d|^2 = r^2
    b = px * dx + py * dy
    c = px * px + py * py - hx * hx
    disc = b * b - c
    root = torch.sqrt(disc.clamp(min=0.0))
    t_in, t_out = -b - root, -b + root
    t_cyl = torch.where(t_in >= 0.0, t_in, t_out)
    t_cyl = torch.where((disc >= 0.0) & (t_cyl >= 0.0), t_cyl, torch.full_like(t_cyl, _BIG))
    # box: slab test in the box frame
    cs, sn = torch.cos(yaw), torch.sin(yaw)
    lx, ly = cs * px + sn * py, -sn * px + cs * py
    ldx, ldy = cs * dx + sn * dy, -sn * dx + cs * dy
    eps = 1e-9
    inv_x = 1.0 / torch.where(ldx.abs() < eps, torch.full_like(ldx, eps), ldx)
    inv_y = 1.0 / torch.where(ldy.abs() < eps, torch.full_like(ldy, eps), ldy)
    ax, bx = (-hx - lx) * inv_x, (hx - lx) * inv_x
    ay, by = (-hy - ly) * inv_y, (hy - ly) * inv_y
    near = torch.maximum(torch.minimum(ax, bx), torch.minimum(ay, by))
    far = torch.minimum(torch.maximum(ax, bx), torch.maximum(ay, by))
    t_box = torch.where(near >= 0.0, near, far)
    t_box = torch.where((near <= far) & (far >= 0.0), t_box, torch.full_like(t_box, _BIG))
    t = torch.where(kind == 1, t_box, t_cyl)
    return torch.where(kind >= 0, t, torch.full_like(t, _BIG))


def cast_fan_single_origin(base_pos_w: torch.Tensor, yaw_rad: torch.Tensor, kind: torch.Tensor, center_xy_m: torch.Tensor,
                           half_extent_m: torch.Tensor, obstacle_yaw_rad: torch.Tensor, height_m: torch.Tensor,
                           obstacle_vel_xy: torch.Tensor, layer_heights_m=LAYER_HEIGHTS_M,
                           num_rays: int = NUM_RAYS) -> FanHits:
    """Fan from the base origin base_pos_w (N, 3) at each layer height, aligned with yaw_rad (N,); obstacles as
    cast_fan (N, K, ...). Distances are from the base origin. Returns FanHits with O = len(layer_heights_m)."""
    dev = base_pos_w.device
    heading = yaw_rad[:, None] + fan_angles_rad(num_rays).to(dev)[None, :]  # (N, R)
    dx, dy = torch.cos(heading)[..., None], torch.sin(heading)[..., None]
    ox, oy = base_pos_w[:, 0, None, None], base_pos_w[:, 1, None, None]
    obs = lambda t: t[:, None, :]  # noqa: E731  (N, K) -> (N, 1, K)
    t = _footprint_hits(ox, oy, dx, dy, obs(kind.long()), obs(center_xy_m[..., 0]), obs(center_xy_m[..., 1]),
                        obs(half_extent_m[..., 0]), obs(half_extent_m[..., 1]), obs(obstacle_yaw_rad))
    heights = torch.tensor(layer_heights_m, dtype=torch.float32, device=dev)
    z = base_pos_w[:, 2, None] + heights[None, :]  # (N, L)
    covers = (z[..., None] >= 0.0) & (z[..., None] <= height_m[:, None, :])  # (N, L, K)
    t_layer = torch.where(covers[:, :, None, :], t[:, None, :, :], torch.full_like(t[:, None], _BIG))  # (N, L, R, K)
    best, best_id = t_layer.min(dim=-1)
    miss = best >= _BIG
    dist = torch.sqrt(best.square() + heights[None, :, None].square())
    dist = torch.where(miss, torch.full_like(dist, MISS_DISTANCE_M), dist)
    ids = torch.where(miss, torch.full_like(best_id, -1), best_id).to(torch.int32)
    k = best_id.clamp(min=0)
    vel = torch.gather(obstacle_vel_xy[:, None, :, :].expand(-1, k.shape[1], -1, -1), 2,
                       k[..., None].expand(-1, -1, -1, 2))
    vel = torch.where(miss[..., None], torch.zeros_like(vel), vel)
    return FanHits(dist, ids, vel)
