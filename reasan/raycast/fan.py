"""The horizontal ray fan of the shield and navigation policies, batched over worlds (warp kernel,
CPU and CUDA).

Rays are yaw-aligned and horizontal: ray k of an origin points at heading yaw - 180 deg + 2k deg (ray 90
forward, counter-clockwise). Each ray returns the distance to the nearest obstacle (vertical cylinders
and yaw-rotated boxes standing on the ground), the id of the obstacle it hit and that obstacle's
velocity, which the shield's time-to-collision reward needs. Distances follow MuJoCo's ``mj_ray``:
the first surface along the ray, so a ray starting inside an obstacle returns its exit distance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from reasan.devices import import_warp, warp_device
from reasan.interface import NUM_RAYS
from reasan.errors import ReasanError

wp = import_warp()
if wp is not None:  # without warp the module still serves its layout; cast_fan then says what to install
    from reasan.raycast.primitives import ray_box, ray_cylinder, reported_distance

LAYER_HEIGHTS_M = (0.0, 0.1, 0.2)
"""Heights of the three ray layers above the base origin."""
MULTI_ORIGINS_XY_M = ((0.0, 0.0), (0.3, 0.15), (0.3, -0.15), (-0.4, 0.15), (-0.4, -0.15), (0.3, 0.0), (-0.4, 0.0),
                      (0.1, 0.15), (0.1, -0.15), (-0.2, 0.15), (-0.2, -0.15))
"""The release's 11 origins over the body footprint (base frame, yaw-aligned) for ground-truth rays."""
MISS_DISTANCE_M = 1.0e6
"""Distance written for rays that hit nothing (clip downstream)."""
KIND_CYLINDER, KIND_BOX, KIND_UNUSED = 0, 1, -1


@dataclass
class FanHits:
    """distance_m (N, O, R): from each world's reference point to the hit (MISS_DISTANCE_M on a miss);
    obstacle_id (N, O, R) int32, -1 on a miss; obstacle_vel_xy (N, O, R, 2) m/s of the hit obstacle."""

    distance_m: torch.Tensor
    obstacle_id: torch.Tensor
    obstacle_vel_xy: torch.Tensor


def fan_angles_rad(num_rays: int = NUM_RAYS) -> torch.Tensor:
    """Ray headings relative to the base yaw, (num_rays,): -pi + k * 2pi/num_rays."""
    return -math.pi + torch.arange(num_rays, dtype=torch.float32) * (2.0 * math.pi / num_rays)


if wp is not None:

    @wp.kernel
    def _fan_kernel(
        origins: wp.array3d(dtype=wp.float32), reference: wp.array2d(dtype=wp.float32),
        yaw: wp.array(dtype=wp.float32), angles: wp.array(dtype=wp.float32),
        kind: wp.array2d(dtype=wp.int32), center: wp.array3d(dtype=wp.float32), half: wp.array3d(dtype=wp.float32),
        obst_yaw: wp.array2d(dtype=wp.float32), height: wp.array2d(dtype=wp.float32),
        vel: wp.array3d(dtype=wp.float32), num_obstacles: int, use_reference: int,
        dist_out: wp.array3d(dtype=wp.float32), id_out: wp.array3d(dtype=wp.int32), vel_out: wp.array4d(dtype=wp.float32),
    ):
        w, o, r = wp.tid()
        ox = origins[w, o, 0]
        oy = origins[w, o, 1]
        oz = origins[w, o, 2]
        heading = yaw[w] + angles[r]
        dx = wp.cos(heading)
        dy = wp.sin(heading)
        start = wp.vec3(ox, oy, oz)
        along = wp.vec3(dx, dy, 0.0)
        best = float(1.0e30)
        best_id = int(-1)
        for k in range(num_obstacles):
            kk = kind[w, k]
            if kk < 0:
                continue
            t = float(-1.0)  # horizontal ray: the primitives' z slab is the height check
            if kk == 0:
                t = ray_cylinder(start, along, center[w, k, 0], center[w, k, 1], half[w, k, 0], height[w, k])
            else:
                t = ray_box(start, along, center[w, k, 0], center[w, k, 1], half[w, k, 0], half[w, k, 1], obst_yaw[w, k], height[w, k])
            if t >= 0.0 and t < best:
                best = t
                best_id = k
        if best_id < 0:
            dist_out[w, o, r] = 1.0e6
            id_out[w, o, r] = -1
            vel_out[w, o, r, 0] = 0.0
            vel_out[w, o, r, 1] = 0.0
            return
        ref = wp.vec3(reference[w, 0], reference[w, 1], reference[w, 2])
        dist_out[w, o, r] = reported_distance(start, dx, dy, best, ref, use_reference)
        id_out[w, o, r] = best_id
        vel_out[w, o, r, 0] = vel[w, best_id, 0]
        vel_out[w, o, r, 1] = vel[w, best_id, 1]


def cast_fan(
    origins_w: torch.Tensor, yaw_rad: torch.Tensor, kind: torch.Tensor, center_xy_m: torch.Tensor,
    half_extent_m: torch.Tensor, obstacle_yaw_rad: torch.Tensor, height_m: torch.Tensor,
    obstacle_vel_xy: torch.Tensor, reference_w: torch.Tensor | None = None, num_rays: int = NUM_RAYS,
) -> FanHits:
    """Cast num_rays horizontal rays from every origin.

    origins_w (N, O, 3) world ray starts; yaw_rad (N,) heading the fan is aligned with; obstacles as in
    reasan.scene.layouts.ObstacleLayout: kind (N, K) (0 cylinder, 1 box, -1 unused), center_xy_m (N, K, 2),
    half_extent_m (N, K, 2) (cylinder radius in [..., 0]), obstacle_yaw_rad (N, K), height_m (N, K) (bottom at
    z = 0), obstacle_vel_xy (N, K, 2). reference_w (N, 3): distances are measured from it (the base origin,
    as the release); None measures along each ray from its start.
    """
    if wp is None:
        raise ReasanError("the ray fan needs warp-lang: pip install warp-lang==1.20.1")
    n, num_origins, _ = origins_w.shape
    dev = origins_w.device
    f32 = lambda x: x.to(device=dev, dtype=torch.float32).contiguous()  # noqa: E731
    use_reference = int(reference_w is not None)
    if reference_w is None:
        reference_w = origins_w[:, 0]
    dist = torch.empty(n, num_origins, num_rays, device=dev)
    ids = torch.empty(n, num_origins, num_rays, dtype=torch.int32, device=dev)
    vel = torch.empty(n, num_origins, num_rays, 2, device=dev)
    num_obstacles = int(kind.shape[1])
    wp.init()
    wp_dev = warp_device(dev)
    wp.launch(_fan_kernel, dim=(n, num_origins, num_rays), device=wp_dev, inputs=[
        wp.from_torch(f32(origins_w)), wp.from_torch(f32(reference_w)), wp.from_torch(f32(yaw_rad)),
        wp.from_torch(fan_angles_rad(num_rays).to(dev)), wp.from_torch(kind.to(device=dev, dtype=torch.int32).contiguous()),
        wp.from_torch(f32(center_xy_m)), wp.from_torch(f32(half_extent_m)), wp.from_torch(f32(obstacle_yaw_rad)),
        wp.from_torch(f32(height_m)), wp.from_torch(f32(obstacle_vel_xy)), num_obstacles, use_reference,
        wp.from_torch(dist), wp.from_torch(ids), wp.from_torch(vel)])
    return FanHits(dist, ids, vel)


def normalized_rays(distance_m: torch.Tensor, clip_m: float = 3.0, noise: float = 0.0,
                    generator: torch.Generator | None = None) -> torch.Tensor:
    """Min over all origins and layers, clipped and divided by clip_m: (N, O, R) -> (N, R) in [0, 1], plus
    optional uniform noise U(-noise, noise) on the normalised value (the release trains with 0.05)."""
    rays = distance_m.amin(dim=1).clamp(max=clip_m) / clip_m
    if noise > 0.0:
        rays = rays + noise * (2.0 * torch.rand(rays.shape, generator=generator, device=rays.device) - 1.0)
    return rays


def fan_origins_w(base_pos_w: torch.Tensor, base_yaw_rad: torch.Tensor,
                  offsets_xy_m=((0.0, 0.0),), layer_heights_m=LAYER_HEIGHTS_M) -> torch.Tensor:
    """World ray starts (N, len(offsets) * len(layers), 3), origin-major: yaw-aligned base-frame offsets
    (gravity-aligned, horizontal), each at every layer height above the base origin."""
    dev = base_pos_w.device
    offsets = torch.tensor(offsets_xy_m, dtype=torch.float32, device=dev)  # (O, 2)
    heights = torch.tensor(layer_heights_m, dtype=torch.float32, device=dev)  # (L,)
    c, s = torch.cos(base_yaw_rad)[:, None], torch.sin(base_yaw_rad)[:, None]
    x = base_pos_w[:, None, 0] + c * offsets[None, :, 0] - s * offsets[None, :, 1]  # (N, O)
    y = base_pos_w[:, None, 1] + s * offsets[None, :, 0] + c * offsets[None, :, 1]
    xy = torch.stack([x, y], dim=-1)[:, :, None, :].expand(-1, -1, len(heights), -1)  # (N, O, L, 2)
    z = (base_pos_w[:, None, None, 2] + heights[None, None, :]).expand(-1, len(offsets), -1)
    return torch.cat([xy, z[..., None]], dim=-1).reshape(base_pos_w.shape[0], -1, 3)
