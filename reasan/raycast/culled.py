"""Ray casts against each world's nearby obstacles only (the ones within CULL_M of the base), fused over the
three fan layers: the ground-truth fan of many origins and the Mid-360 LiDAR, as the estimator's data
collection and evaluation need them. Same values as reasan.raycast.fan / .lidar within CULL_M."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from reasan.devices import import_warp, warp_device
from reasan.raycast.fan import LAYER_HEIGHTS_M, fan_angles_rad
from reasan.raycast.primitives import ray_box, ray_cylinder

wp = import_warp()

CULL_M = 3.6
"""Nothing farther than this (obstacle gap from the base origin, ray length) can reach the 3 m outputs:
a GT ray starts <= 0.45 m from the base and is clipped at 3 m from it; a LiDAR point is kept at r < 3 m
from the base, its sensor sits <= 0.33 m from the base and its range noise is 0.1 m."""

if wp is not None:

    @wp.func
    def _circle_entry(ox: float, oy: float, dx: float, dy: float, cx: float, cy: float, radius: float) -> wp.vec2:
        # ray parameters (t_in, t_out) where the ray's horizontal projection crosses the circle; t_in > t_out: never
        a = dx * dx + dy * dy
        if a < 1.0e-12:  # vertical ray: inside the circle for all t, or never
            ex = ox - cx
            ey = oy - cy
            if ex * ex + ey * ey > radius * radius:
                return wp.vec2(1.0, -1.0)
            return wp.vec2(-1.0e30, 1.0e30)
        fx = cx - ox
        fy = cy - oy
        along = fx * dx + fy * dy
        perp = fx * dy - fy * dx
        chord2 = radius * radius * a - perp * perp
        if chord2 < 0.0:
            return wp.vec2(1.0, -1.0)
        half = wp.sqrt(chord2)
        return wp.vec2((along - half) / a, (along + half) / a)

    @wp.func
    def _hit(o: wp.vec3, d: wp.vec3, kk: int, cx: float, cy: float, hx: float, hy: float, yaw: float, h: float,
             bound: float, best: float) -> float:
        # ray_box / ray_cylinder behind a bounding-circle and height test that skips obstacles the ray cannot
        # reach before `best`
        span = _circle_entry(o[0], o[1], d[0], d[1], cx, cy, bound)
        if span[0] > span[1] or span[1] < 0.0 or span[0] >= best:
            return -1.0
        if d[2] >= 0.0 and o[2] + d[2] * wp.max(span[0], 0.0) > h:  # above the top and climbing
            return -1.0
        if kk == 0:
            return ray_cylinder(o, d, cx, cy, hx, h)
        return ray_box(o, d, cx, cy, hx, hy, yaw, h)

    @wp.kernel
    def _gt_fan_kernel(
        origins_xy: wp.array3d(dtype=wp.float32), reference: wp.array2d(dtype=wp.float32),
        layers: wp.array(dtype=wp.float32), yaw: wp.array(dtype=wp.float32), angles: wp.array(dtype=wp.float32),
        kind: wp.array2d(dtype=wp.int32), center: wp.array3d(dtype=wp.float32), half: wp.array3d(dtype=wp.float32),
        obst_yaw: wp.array2d(dtype=wp.float32), height: wp.array2d(dtype=wp.float32),
        bound: wp.array2d(dtype=wp.float32), gap: wp.array2d(dtype=wp.float32), num_obstacles: int, cap: float,
        dist_out: wp.array3d(dtype=wp.float32),
    ):
        # one thread per (world, origin, ray), all layers at once: a horizontal ray meets an obstacle at the
        # same t at every height inside it
        w, o, r = wp.tid()
        ox = origins_xy[w, o, 0]
        oy = origins_xy[w, o, 1]
        rx = ox - reference[w, 0]
        ry = oy - reference[w, 1]
        offset = wp.sqrt(rx * rx + ry * ry)
        heading = yaw[w] + angles[r]
        along = wp.vec3(wp.cos(heading), wp.sin(heading), 0.0)
        start = wp.vec3(ox, oy, 0.0)
        best0 = float(cap)
        best1 = float(cap)
        best2 = float(cap)
        z0 = reference[w, 2] + layers[0]
        z1 = reference[w, 2] + layers[1]
        z2 = reference[w, 2] + layers[2]
        for k in range(num_obstacles):
            if gap[w, k] - offset > wp.max(best0, wp.max(best1, best2)):
                break  # sorted by gap from the reference: no later obstacle comes closer
            kk = kind[w, k]
            if kk < 0:
                continue
            h = height[w, k]
            t = _hit(start, along, kk, center[w, k, 0], center[w, k, 1], half[w, k, 0], half[w, k, 1],
                     obst_yaw[w, k], 1.0e6, bound[w, k], wp.max(best0, wp.max(best1, best2)))
            if t < 0.0:
                continue
            if z0 >= 0.0 and z0 <= h and t < best0:
                best0 = t
            if z1 >= 0.0 and z1 <= h and t < best1:
                best1 = t
            if z2 >= 0.0 and z2 <= h and t < best2:
                best2 = t
        out = float(1.0e6)
        for layer in range(3):
            t = best0
            dz = layers[0]
            if layer == 1:
                t = best1
                dz = layers[1]
            if layer == 2:
                t = best2
                dz = layers[2]
            if t < cap:
                hx = rx + t * along[0]
                hy = ry + t * along[1]
                out = wp.min(out, wp.sqrt(hx * hx + hy * hy + dz * dz))
        dist_out[w, o, r] = out

    @wp.kernel
    def _lidar_culled_kernel(
        origin: wp.array2d(dtype=wp.float32), reference: wp.array2d(dtype=wp.float32),
        base_quat: wp.array2d(dtype=wp.float32), dirs: wp.array3d(dtype=wp.float32),
        kind: wp.array2d(dtype=wp.int32), center: wp.array3d(dtype=wp.float32), half: wp.array3d(dtype=wp.float32),
        obst_yaw: wp.array2d(dtype=wp.float32), height: wp.array2d(dtype=wp.float32),
        bound: wp.array2d(dtype=wp.float32), gap: wp.array2d(dtype=wp.float32), top: wp.array(dtype=wp.float32),
        num_obstacles: int, cap: float, dist_out: wp.array2d(dtype=wp.float32),
    ):
        w, r = wp.tid()
        q = wp.quat(base_quat[w, 1], base_quat[w, 2], base_quat[w, 3], base_quat[w, 0])  # warp: xyzw
        o = wp.vec3(origin[w, 0], origin[w, 1], origin[w, 2])
        d = wp.quat_rotate(q, wp.vec3(dirs[w, r, 0], dirs[w, r, 1], dirs[w, r, 2]))
        rx = o[0] - reference[w, 0]
        ry = o[1] - reference[w, 1]
        offset = wp.sqrt(rx * rx + ry * ry)
        horizontal = wp.sqrt(d[0] * d[0] + d[1] * d[1])
        best = float(cap)
        found = int(0)
        if d[2] < -1.0e-12:
            tg = -o[2] / d[2]
            if tg >= 0.0 and tg < best:
                best = tg
                found = 1
        reach = best  # obstacles are tested up to here; a climbing ray leaves them above the tallest top
        if d[2] > 1.0e-12 and o[2] <= top[w]:
            reach = wp.min(reach, (top[w] - o[2]) / d[2])
        for k in range(num_obstacles):
            if gap[w, k] - offset > reach * horizontal:
                break  # sorted by gap from the reference: no later obstacle comes closer
            kk = kind[w, k]
            if kk < 0:
                continue
            t = _hit(o, d, kk, center[w, k, 0], center[w, k, 1], half[w, k, 0], half[w, k, 1], obst_yaw[w, k],
                     height[w, k], bound[w, k], best)
            if t >= 0.0 and t < best:
                best = t
                reach = wp.min(reach, t)
                found = 1
        if found == 0:
            best = 1.0e6
        dist_out[w, r] = best


def _f32(x: torch.Tensor) -> torch.Tensor:
    return x.to(dtype=torch.float32).contiguous()


def _bounding_radius(kind: torch.Tensor, half_extent_m: torch.Tensor) -> torch.Tensor:
    """Radius (N, K) of a circle about each obstacle's centre holding its footprint (a hair larger)."""
    return torch.where(kind == 1, half_extent_m.norm(dim=-1), half_extent_m[..., 0]) * 1.001 + 1.0e-4


@dataclass
class NearObstacles:
    """Each world's obstacles near a reference point, sorted by ``gap`` (N, K) (bounding-circle distance from
    the reference, inf for padding), padded with unused slots (kind -1); ``top`` (N,) the tallest height."""

    kind: torch.Tensor
    center_xy_m: torch.Tensor
    half_extent_m: torch.Tensor
    yaw_rad: torch.Tensor
    height_m: torch.Tensor
    bound_m: torch.Tensor
    gap_m: torch.Tensor
    top_m: torch.Tensor

    def kernel_inputs(self) -> list:
        return [wp.from_torch(self.kind.to(torch.int32).contiguous())] + [
            wp.from_torch(_f32(t)) for t in (self.center_xy_m, self.half_extent_m, self.yaw_rad, self.height_m,
                                             self.bound_m, self.gap_m)]


def obstacles_within(layout, xy: torch.Tensor, radius_m: float = CULL_M) -> NearObstacles:
    """Each world's obstacles whose bounding circle comes within radius_m of xy (N, 2), nearest first."""
    bound = _bounding_radius(layout.kind, layout.half_extent_m)
    gap = (layout.center_xy_m - xy[:, None, :]).norm(dim=-1) - bound
    near = layout.active & (gap < radius_m)
    k = max(int(near.sum(dim=1).max()), 1)
    gap = torch.where(near, gap, torch.full_like(gap, math.inf))
    gap, idx = gap.topk(k, dim=1, largest=False)

    def take(t: torch.Tensor) -> torch.Tensor:
        return torch.gather(t, 1, idx.view(*idx.shape, *([1] * (t.ndim - 2))).expand(*idx.shape, *t.shape[2:]))

    used = torch.isfinite(gap)
    height = take(layout.height_m)
    top = torch.where(used, height, torch.zeros_like(height)).amax(dim=1)
    return NearObstacles(torch.where(used, take(layout.kind), torch.full_like(idx, -1, dtype=layout.kind.dtype)),
                         take(layout.center_xy_m), take(layout.half_extent_m), take(layout.yaw_rad), height,
                         take(bound), torch.where(used, gap, torch.full_like(gap, 1.0e30)), top)


def cast_gt_fan(origins_xy_w: torch.Tensor, reference_w: torch.Tensor, yaw_rad: torch.Tensor, near: NearObstacles,
                layer_heights_m=LAYER_HEIGHTS_M, cap_m: float = CULL_M) -> torch.Tensor:
    """Distances (N, O, 180) from reference_w (N, 3) to the first hit of horizontal rays from each origin
    origins_xy_w (N, O, 2) at the three layer heights above the reference, min over the layers; the same
    values as reasan.raycast.fan.cast_fan for hits closer than cap_m along their ray (others read 1e6)."""
    n, num_origins, _ = origins_xy_w.shape
    dev = origins_xy_w.device
    if len(layer_heights_m) != 3:
        raise ValueError(f"the fused fan kernel takes 3 layers, got {len(layer_heights_m)}")
    dist = torch.empty(n, num_origins, len(fan_angles_rad()), device=dev)
    wp.init()
    wp.launch(_gt_fan_kernel, dim=tuple(dist.shape), device=warp_device(dev), inputs=[
        wp.from_torch(_f32(origins_xy_w)), wp.from_torch(_f32(reference_w)),
        wp.from_torch(torch.tensor(layer_heights_m, dtype=torch.float32, device=dev)), wp.from_torch(_f32(yaw_rad)),
        wp.from_torch(fan_angles_rad().to(dev)), *near.kernel_inputs(), int(near.kind.shape[1]), float(cap_m),
        wp.from_torch(dist)])
    return dist


def cast_lidar_culled(origin_w: torch.Tensor, reference_w: torch.Tensor, base_quat_w: torch.Tensor,
                      directions: torch.Tensor, near: NearObstacles, cap_m: float = CULL_M) -> torch.Tensor:
    """Ranges (N, R) from the sensor origins origin_w (N, 3) along directions (N, R, 3) (sensor frame = base
    frame, rotated by base_quat_w wxyz) to the ground plane or an obstacle; the same values as
    reasan.raycast.lidar.cast_lidar for hits closer than cap_m (others read reasan.raycast.lidar.LIDAR_MISS_M, 1e6). ``near`` holds the
    obstacles sorted by gap from reference_w (N, 3)."""
    n, dev = origin_w.shape[0], origin_w.device
    out = torch.empty(n, directions.shape[1], device=dev)
    wp.init()
    wp.launch(_lidar_culled_kernel, dim=tuple(out.shape), device=warp_device(dev), inputs=[
        wp.from_torch(_f32(origin_w)), wp.from_torch(_f32(reference_w)), wp.from_torch(_f32(base_quat_w)),
        wp.from_torch(_f32(directions)), *near.kernel_inputs(), wp.from_torch(_f32(near.top_m)),
        int(near.kind.shape[1]), float(cap_m), wp.from_torch(out)])
    return out
