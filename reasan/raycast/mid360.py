"""The simulated Livox Mid-360 of N worlds: the scan pattern's sliding window, a per-episode mount drift, range
noise and the 30 x 180 spherical grid of one frame."""

from __future__ import annotations

import torch

from reasan.raycast.culled import CULL_M, NearObstacles, cast_lidar_culled
from reasan.raycast.lidar import noisy_ranges
from reasan.raycast.lidar_grid import bin_points, hit_points_base
from reasan.raycast.lidar_pattern import MOUNT_POS_BASE_M, RAYS_PER_FRAME, cached_pattern, directions_sensor_frame

LIDAR_DRIFT_M = 0.03
LIDAR_RANGE_NOISE_M = 0.1
LIDAR_MAX_RANGE_M = 10.0


def symmetric_noise(half: float, shape, generator: torch.Generator) -> torch.Tensor:
    """U(-half, half) of the given shape (CPU)."""
    return half * (2.0 * torch.rand(shape, generator=generator) - 1.0)


class Mid360:
    """The simulated Mid-360 of N worlds: sliding pattern window, per-episode drift, range grid."""

    def __init__(self, num_worlds: int, generator: torch.Generator, rays_per_frame: int = RAYS_PER_FRAME):
        pattern = torch.from_numpy(cached_pattern().copy())
        self.dirs_s = directions_sensor_frame(pattern).float()  # (M, 3)
        self.rays_per_frame = rays_per_frame
        self.generator = generator
        frames_in_table = max(len(pattern) // rays_per_frame, 1)
        self.window = torch.randint(0, frames_in_table, (num_worlds,), generator=generator)
        self.drift_b = torch.zeros(num_worlds, 3)
        self.mount = torch.tensor(MOUNT_POS_BASE_M, dtype=torch.float32)
        self.reset(torch.arange(num_worlds))

    def reset(self, ids: torch.Tensor) -> None:
        """New per-episode drift for these worlds."""
        if ids.numel():
            self.drift_b[ids] = symmetric_noise(LIDAR_DRIFT_M, (int(ids.numel()), 3), self.generator)

    def directions(self) -> torch.Tensor:
        """(N, R, 3) the rays of each world's current pattern window, sensor frame (= base frame: not rotated)."""
        rows = (self.window[:, None] * self.rays_per_frame + torch.arange(self.rays_per_frame)[None]) % len(self.dirs_s)
        return self.dirs_s[rows]

    def origin_w(self, base_pos_w: torch.Tensor, base_quat_w: torch.Tensor) -> torch.Tensor:
        """(N, 3) the true sensor origins: nominal mount + this episode's drift, carried by the base pose."""
        from reasan.geometry import quat_rotate

        return base_pos_w + quat_rotate(base_quat_w, self.mount[None] + self.drift_b)

    def scan(self, base_pos_w: torch.Tensor, base_quat_w: torch.Tensor, near: NearObstacles,
             static=None) -> torch.Tensor:
        """One frame (N, 30, 180) m from the base poses (wxyz quaternion) and each world's obstacles near the
        base (``obstacles_within``), and the static geometry of a reasan.raycast.bvh.StaticBvh where given (the
        nearer hit counts; both capped at CULL_M); advances the pattern window."""
        dirs = self.directions()
        # the drift moves the true sensor origin; the points below are placed from the nominal mount
        origin = self.origin_w(base_pos_w, base_quat_w)
        rng = cast_lidar_culled(origin, base_pos_w, base_quat_w, dirs, near)
        if static is not None:
            from reasan.raycast.bvh import cast_lidar_bvh

            rng = torch.minimum(rng, cast_lidar_bvh(origin, base_quat_w, dirs, static, cap_m=CULL_M))
        rng = noisy_ranges(rng, LIDAR_RANGE_NOISE_M, LIDAR_MAX_RANGE_M, self.generator)
        points, valid = hit_points_base(self.mount, dirs, rng)
        self.window += 1
        return bin_points(points, valid)
