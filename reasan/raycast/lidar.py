"""3-D LiDAR ray casting against the ground plane and the obstacles, batched over worlds (warp kernel).

The sensor sits at a mount point in the base frame with the base's full orientation; each frame casts
the rays of one slice of the scan pattern (reasan.raycast.lidar_pattern). Obstacles are the vertical
primitives of reasan.scene.layouts.ObstacleLayout (bottom at z = 0), the ground is the plane z = 0.
Distances follow MuJoCo's mj_ray (first surface along the ray; exit distance from inside).
"""

from __future__ import annotations

import torch

from reasan.errors import ReasanError

try:
    import warp as wp

    wp.config.quiet = True
except ImportError:
    wp = None

LIDAR_MISS_M = 1.0e6

if wp is not None:

    @wp.func
    def _slab(o: float, d: float, lo: float, hi: float, t_near: float, t_far: float) -> wp.vec2:
        # returns updated (t_near, t_far); an empty interval is signalled by t_near > t_far
        if wp.abs(d) < 1.0e-12:
            if o < lo or o > hi:
                return wp.vec2(1.0, -1.0)
            return wp.vec2(t_near, t_far)
        t1 = (lo - o) / d
        t2 = (hi - o) / d
        return wp.vec2(wp.max(t_near, wp.min(t1, t2)), wp.min(t_far, wp.max(t1, t2)))

    @wp.func
    def _first_t(t_near: float, t_far: float) -> float:
        if t_near > t_far or t_far < 0.0:
            return -1.0
        if t_near >= 0.0:
            return t_near
        return t_far

    @wp.func
    def _ray_box3(o: wp.vec3, d: wp.vec3, cx: float, cy: float, hx: float, hy: float, yaw: float, h: float) -> float:
        c = wp.cos(yaw)
        s = wp.sin(yaw)
        px = c * (o[0] - cx) + s * (o[1] - cy)
        py = -s * (o[0] - cx) + c * (o[1] - cy)
        ux = c * d[0] + s * d[1]
        uy = -s * d[0] + c * d[1]
        iv = wp.vec2(-1.0e30, 1.0e30)
        iv = _slab(px, ux, -hx, hx, iv[0], iv[1])
        iv = _slab(py, uy, -hy, hy, iv[0], iv[1])
        iv = _slab(o[2], d[2], 0.0, h, iv[0], iv[1])
        return _first_t(iv[0], iv[1])

    @wp.func
    def _ray_cylinder3(o: wp.vec3, d: wp.vec3, cx: float, cy: float, r: float, h: float) -> float:
        fx = o[0] - cx
        fy = o[1] - cy
        a = d[0] * d[0] + d[1] * d[1]
        t_near = float(-1.0e30)
        t_far = float(1.0e30)
        if a < 1.0e-12:  # vertical ray: inside the disc or never
            if fx * fx + fy * fy > r * r:
                return -1.0
        else:
            b = fx * d[0] + fy * d[1]
            cc = fx * fx + fy * fy - r * r
            disc = b * b - a * cc
            if disc < 0.0:
                return -1.0
            sq = wp.sqrt(disc)
            t_near = (-b - sq) / a
            t_far = (-b + sq) / a
        iv = _slab(o[2], d[2], 0.0, h, t_near, t_far)
        return _first_t(iv[0], iv[1])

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
                t = _ray_cylinder3(o, d, center[w, k, 0], center[w, k, 1], half[w, k, 0], height[w, k])
            else:
                t = _ray_box3(o, d, center[w, k, 0], center[w, k, 1], half[w, k, 0], half[w, k, 1], obst_yaw[w, k], height[w, k])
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
    wp.launch(_lidar_kernel, dim=(n, dirs.shape[1]), device=wp.device_from_torch(dev), inputs=[
        wp.from_torch(f32(base_pos_w)), wp.from_torch(f32(base_quat_w)),
        wp.from_torch(torch.tensor(mount_pos_b, dtype=torch.float32, device=dev)), wp.from_torch(f32(dirs)),
        wp.from_torch(kind.to(device=dev, dtype=torch.int32).contiguous()), wp.from_torch(f32(center_xy_m)),
        wp.from_torch(f32(half_extent_m)), wp.from_torch(f32(obstacle_yaw_rad)), wp.from_torch(f32(height_m)),
        int(kind.shape[1]), int(hit_ground), wp.from_torch(out)])
    return out
