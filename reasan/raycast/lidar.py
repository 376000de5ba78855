"""3-D LiDAR ray casting against the ground plane and the obstacles, batched over worlds (warp kernel).

The sensor sits at a mount point in the base frame with the base's full orientation; each frame casts
the rays of one slice of the scan pattern (reasan.raycast.lidar_pattern). Obstacles are the vertical
primitives of reasan.scene.layouts.ObstacleLayout (bottom at z = 0), the ground is the plane z = 0.
Distances follow MuJoCo's mj_ray (first surface along the ray; exit distance from inside).
"""

from __future__ import annotations

import torch

from reasan.devices import import_warp, warp_device
from reasan.errors import ReasanError
from reasan.raycast.primitives import ray_box, ray_cylinder

wp = import_warp()

LIDAR_MISS_M = 1.0e6

if wp is not None:

    @wp.kernel
    def _lidar_kernel(
        base_pos: wp.array2d(dtype=wp.float32), base_quat: wp.array2d(dtype=wp.float32),
        mount: wp.array(dtype=wp.float32), dirs: wp.array3d(dtype=wp.float32),
        kind: wp.array2d(dtype=wp.int32), center: wp.array3d(dtype=wp.float32), half: wp.array3d(dtype=wp.float32),
        obst_yaw: wp.array2d(dtype=wp.float32), height: wp.array2d(dtype=wp.float32), num_obstacles: int,
        hit_ground: int, dist_out: wp.array2d(dtype=wp.float32),
    ):
        w, r = wp.tid()
        q = wp.quat(base_quat[w, 1], base_quat[w, 2], base_quat[w, 3], base_quat[w, 0])  # warp: xyzw
        o = wp.vec3(base_pos[w, 0], base_pos[w, 1], base_pos[w, 2]) + wp.quat_rotate(q, wp.vec3(mount[0], mount[1], mount[2]))
        d = wp.quat_rotate(q, wp.vec3(dirs[w, r, 0], dirs[w, r, 1], dirs[w, r, 2]))
        best = float(1.0e30)
        if hit_ground != 0 and d[2] < -1.0e-12:
            tg = -o[2] / d[2]
            if tg >= 0.0:
                best = tg
        for k in range(num_obstacles):
            kk = kind[w, k]
            if kk < 0:
                continue
            t = float(-1.0)
            if kk == 0:
                t = ray_cylinder(o, d, center[w, k, 0], center[w, k, 1], half[w, k, 0], height[w, k])
            else:
                t = ray_box(o, d, center[w, k, 0], center[w, k, 1], half[w, k, 0], half[w, k, 1], obst_yaw[w, k], height[w, k])
            if t >= 0.0 and t < best:
                best = t
        if best >= 1.0e29:
            best = 1.0e6
        dist_out[w, r] = best


def cast_lidar(
    base_pos_w: torch.Tensor, base_quat_w: torch.Tensor, mount_pos_b: tuple[float, float, float],
    directions_s: torch.Tensor, kind: torch.Tensor, center_xy_m: torch.Tensor, half_extent_m: torch.Tensor,
    obstacle_yaw_rad: torch.Tensor, height_m: torch.Tensor, hit_ground: bool = True,
) -> torch.Tensor:
    """Range (N, R) along each sensor ray, m (LIDAR_MISS_M on a miss).

    base_pos_w (N, 3), base_quat_w (N, 4) wxyz; mount_pos_b the sensor origin in the base frame (the sensor
    is not rotated relative to the base); directions_s (R, 3) or (N, R, 3) unit rays in the sensor frame;
    obstacles as in reasan.scene.layouts.ObstacleLayout.
    """
    if wp is None:
        raise ReasanError("LiDAR casting needs warp-lang: pip install warp-lang==1.20.1")
    n, dev = base_pos_w.shape[0], base_pos_w.device
    f32 = lambda x: x.to(device=dev, dtype=torch.float32).contiguous()  # noqa: E731
    dirs = directions_s if directions_s.dim() == 3 else directions_s[None].expand(n, -1, -1)
    out = torch.empty(n, dirs.shape[1], device=dev)
    wp.init()
    wp.launch(_lidar_kernel, dim=(n, dirs.shape[1]), device=warp_device(dev), inputs=[
        wp.from_torch(f32(base_pos_w)), wp.from_torch(f32(base_quat_w)),
        wp.from_torch(torch.tensor(mount_pos_b, dtype=torch.float32, device=dev)), wp.from_torch(f32(dirs)),
        wp.from_torch(kind.to(device=dev, dtype=torch.int32).contiguous()), wp.from_torch(f32(center_xy_m)),
        wp.from_torch(f32(half_extent_m)), wp.from_torch(f32(obstacle_yaw_rad)), wp.from_torch(f32(height_m)),
        int(kind.shape[1]), int(hit_ground), wp.from_torch(out)])
    return out


def noisy_ranges(range_m: torch.Tensor, noise_m: float = 0.1, max_range_m: float = 10.0,
                 generator: torch.Generator | None = None) -> torch.Tensor:
    """The release's preprocessing of raw ranges (N, R): misses -> max_range_m, clip [0, max_range_m], then
    + U(-noise_m, noise_m)."""
    noise = noise_m * (2.0 * torch.rand(range_m.shape, generator=generator, device=range_m.device) - 1.0)
    return range_m.clamp(0.0, max_range_m) + noise
