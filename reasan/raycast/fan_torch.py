"""The horizontal ray fan from one origin per world in pure torch (the policies' training rays).

With a single origin the layers share their xy start and direction, so each ray-obstacle footprint hit is
solved once in 2-D and only the height check differs per layer. Each obstacle is tested only against the
rays that can reach its bounding circle (the angle it subtends plus one ray of margin either side), all
worlds' (obstacle, ray) pairs in one flat batch per shape: most rays of a fan miss most of its obstacles, so
this does a small fraction of the work of testing every pair, with the same values (the skipped pairs are
misses; the tested ones run the same arithmetic). Vectorised by torch on CPU threads or CUDA (one host sync
per call, for the pair count), usable without warp-lang; same conventions and outputs as ``cast_fan`` with
``reference_w`` at the base origin.
"""

from __future__ import annotations

import math

import torch

from reasan.interface import NUM_RAYS
from reasan.raycast.fan import LAYER_HEIGHTS_M, MISS_DISTANCE_M, FanHits, fan_angles_rad

_BIG = 1.0e30
_INSIDE_TOLERANCE = 1.0e-4
"""Relative: an origin this close to a bounding circle counts as inside it (every ray is tested)."""


def _candidate_pairs(first_ray: torch.Tensor, num_pair_rays: torch.Tensor, num_rays: int):
    """Flat (obstacle index (P,), ray index in its world (P,)) for the obstacles (M,) with their first candidate
    ray in [0, num_rays) and their count of candidate rays, consecutive and wrapping around the fan."""
    obstacle = torch.repeat_interleave(torch.arange(num_pair_rays.numel(), device=first_ray.device), num_pair_rays)
    start = torch.cumsum(num_pair_rays, 0) - num_pair_rays
    ray = first_ray.index_select(0, obstacle) + torch.arange(obstacle.numel(), device=first_ray.device)
    ray -= start.index_select(0, obstacle)
    return obstacle, ray - num_rays * (ray >= num_rays)


def _ray_window(offset_x, offset_y, radius_m, yaw_rad, num_rays: int) -> tuple[torch.Tensor, torch.Tensor]:
    """First ray in [0, num_rays) and count of the rays (N, K) that can touch the bounding circles radius_m
    (N, K) at offsets (N, K) from the origins, fans at yaw_rad (N,); all rays from inside a circle."""
    step = 2.0 * math.pi / num_rays
    dist = torch.hypot(offset_x, offset_y)
    half_width = torch.asin((radius_m / dist.clamp(min=1e-9)).clamp(max=1.0))
    bearing = torch.atan2(offset_y, offset_x) - yaw_rad[:, None] + math.pi  # from ray 0's heading
    first = torch.floor((bearing - half_width) / step).long() - 1
    count = torch.ceil((bearing + half_width) / step).long() + 2 - first
    everywhere = (dist <= radius_m * (1.0 + _INSIDE_TOLERANCE)) | (count >= num_rays)
    first = torch.where(everywhere, torch.zeros_like(first), torch.remainder(first, num_rays))
    return first, torch.where(everywhere, torch.full_like(count, num_rays), count)


def _cylinder_hits(dx, dy, px, py, r2) -> torch.Tensor:
    """Entry distance (P,) along unit rays dx, dy into circles (the exit when the ray starts inside), _BIG on a
    miss; px, py: ray start minus centre, r2 = radius^2."""
    b = px * dx + py * dy  # |p + t d|^2 = r^2
    perp = px * dy - py * dx
    disc = r2 - perp * perp  # = b^2 - (|p|^2 - r^2), without cancelling two large squares
    root = torch.sqrt(disc.clamp(min=0.0))
    t_in, t_out = -b - root, -b + root
    t = torch.where(t_in >= 0.0, t_in, t_out)
    return torch.where((disc >= 0.0) & (t >= 0.0), t, _BIG)


def _box_hits(dx, dy, cs, sn, lo_x, hi_x, lo_y, hi_y) -> torch.Tensor:
    """Entry distance (P,) along rays dx, dy into boxes (the exit when the ray starts inside), _BIG on a miss:
    slab test in the box frame (cos/sin of its yaw cs, sn; slab bounds minus the ray start in that frame)."""
    ldx, ldy = cs * dx + sn * dy, -sn * dx + cs * dy
    eps = 1e-9
    inv_x = 1.0 / torch.where(ldx.abs() < eps, torch.full_like(ldx, eps), ldx)
    inv_y = 1.0 / torch.where(ldy.abs() < eps, torch.full_like(ldy, eps), ldy)
    ax, bx = lo_x * inv_x, hi_x * inv_x
    ay, by = lo_y * inv_y, hi_y * inv_y
    near = torch.maximum(torch.minimum(ax, bx), torch.minimum(ay, by))
    far = torch.minimum(torch.maximum(ax, bx), torch.maximum(ay, by))
    t = torch.where(near >= 0.0, near, far)
    return torch.where((near <= far) & (far >= 0.0), t, _BIG)


def _pair_hits(base_pos_w, yaw_rad, kind, center_xy_m, half_extent_m, obstacle_yaw_rad, relevant, dir_x, dir_y,
               num_rays: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(obstacle (P,) into (N K), ray (P,) into (N R), footprint entry distance (P,)) of every (obstacle, ray)
    pair that can meet: obstacles as cast_fan (N, K, ...), relevant (N, K), ray directions dir_x, dir_y (N R,)."""
    n, k = kind.shape
    flat = lambda t: t.flatten()  # noqa: E731
    hx, hy = half_extent_m[..., 0], half_extent_m[..., 1]
    px, py = base_pos_w[:, 0, None] - center_xy_m[..., 0], base_pos_w[:, 1, None] - center_xy_m[..., 1]  # (N, K)
    cs, sn = torch.cos(obstacle_yaw_rad), torch.sin(obstacle_yaw_rad)
    lx, ly = cs * px + sn * py, -sn * px + cs * py
    is_box = kind == 1
    first, count = _ray_window(-px, -py, torch.where(is_box, torch.hypot(hx, hy), hx), yaw_rad, num_rays)
    count = count * relevant
    box_ids, box_rays = _candidate_pairs(flat(first), flat(count * is_box), num_rays)
    cyl_ids, cyl_rays = _candidate_pairs(flat(first), flat(count * ~is_box), num_rays)
    world_ray0 = flat(torch.arange(n, device=kind.device)[:, None].expand(n, k) * num_rays)
    box_rays, cyl_rays = world_ray0.index_select(0, box_ids) + box_rays, world_ray0.index_select(0, cyl_ids) + cyl_rays
    take = lambda t, ids: flat(t).index_select(0, ids)  # noqa: E731
    t_box = _box_hits(take(dir_x, box_rays), take(dir_y, box_rays), take(cs, box_ids), take(sn, box_ids),
                      take(-hx - lx, box_ids), take(hx - lx, box_ids), take(-hy - ly, box_ids), take(hy - ly, box_ids))
    t_cyl = _cylinder_hits(take(dir_x, cyl_rays), take(dir_y, cyl_rays), take(px, cyl_ids), take(py, cyl_ids),
                           take(hx * hx, cyl_ids))
    return torch.cat([box_ids, cyl_ids]), torch.cat([box_rays, cyl_rays]), torch.cat([t_box, t_cyl])


def _nearest_per_cell(obstacle, ray, t, covers, num_rays: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(distance (N, L, R), _BIG or more on a miss; slot (N, L, R), K on a miss) of the nearest pair hit per
    (world, layer, ray) among the obstacles covering the layer (covers (N, L, K)); pairs as _pair_hits."""
    n, num_layers, k = covers.shape
    dev = t.device
    # + _BIG where the obstacle does not reach the layer (t + 1e30 rounds to >= 1e30, a miss; t + 0.0 is t, -0.0
    # made 0.0)
    above = (~covers).permute(0, 2, 1).reshape(n * k, num_layers).float() * _BIG
    t_layer = t[:, None] + above.index_select(0, obstacle)  # (P, L), >= 0
    # non-negative float32 bit patterns sort like the floats: one int64 min per cell gives the nearest hit and,
    # among equally near ones, the lowest slot (what a min over K gives)
    shift = max(k, 1).bit_length()
    slot = torch.arange(k, device=dev).repeat(n).index_select(0, obstacle)
    key = (t_layer.view(torch.int32).long() << shift) + slot[:, None]
    world = torch.arange(n, device=dev).repeat_interleave(k).index_select(0, obstacle)
    cell = (ray + world * ((num_layers - 1) * num_rays))[:, None] + (torch.arange(num_layers, device=dev) * num_rays)
    none = (int(torch.tensor(_BIG).view(torch.int32)) << shift) + k
    key = torch.full((n * num_layers * num_rays,), none, dtype=torch.long, device=dev).scatter_reduce_(
        0, cell.flatten(), key.flatten(), "amin").view(n, num_layers, num_rays)
    best = (key >> shift).to(torch.int32).view(torch.float32)
    return best, torch.where(best >= _BIG, k, key & ((1 << shift) - 1))


def cast_fan_single_origin(base_pos_w: torch.Tensor, yaw_rad: torch.Tensor, kind: torch.Tensor, center_xy_m: torch.Tensor,
                           half_extent_m: torch.Tensor, obstacle_yaw_rad: torch.Tensor, height_m: torch.Tensor,
                           obstacle_vel_xy: torch.Tensor, layer_heights_m=LAYER_HEIGHTS_M,
                           num_rays: int = NUM_RAYS) -> FanHits:
    """Fan from the base origin base_pos_w (N, 3) at each layer height, aligned with yaw_rad (N,); obstacles as
    cast_fan (N, K, ...), float32. Distances are from the base origin. Returns FanHits with O = len(layer_heights_m)."""
    dev = base_pos_w.device
    n, k = kind.shape
    num_layers = len(layer_heights_m)
    heading = yaw_rad[:, None] + fan_angles_rad(num_rays).to(dev)[None, :]  # (N, R)
    kind = kind.long()
    heights = torch.tensor(layer_heights_m, dtype=torch.float32, device=dev)
    z = base_pos_w[:, 2, None] + heights[None, :]  # (N, L)
    covers = (z[..., None] >= 0.0) & (z[..., None] <= height_m[:, None, :])  # (N, L, K)
    relevant = (kind >= 0) & covers.any(dim=1)  # inactive or below every layer: no pairs
    obstacle, ray, t = _pair_hits(base_pos_w, yaw_rad, kind, center_xy_m, half_extent_m, obstacle_yaw_rad, relevant,
                                  torch.cos(heading).flatten(), torch.sin(heading).flatten(), num_rays)
    best, hit_slot = _nearest_per_cell(obstacle, ray, t, covers, num_rays)
    miss = hit_slot == k
    dist = torch.sqrt(best.square() + heights[None, :, None].square())
    dist = torch.where(miss, torch.full_like(dist, MISS_DISTANCE_M), dist)
    id_of_slot = torch.cat([torch.arange(k, device=dev), torch.tensor([-1], device=dev)]).int()  # slot k: -1
    ids = id_of_slot.index_select(0, hit_slot.flatten())
    # velocities from a table with one zero row per world after its K obstacles, for the rays that hit nothing
    table = torch.cat([obstacle_vel_xy, obstacle_vel_xy.new_zeros(n, 1, 2)], dim=1).reshape(n * (k + 1), 2)
    rows = hit_slot + (torch.arange(n, device=dev) * (k + 1))[:, None, None]
    vel = table.index_select(0, rows.flatten()).view(n, num_layers, num_rays, 2)
    return FanHits(dist, ids.view(n, num_layers, num_rays), vel)
