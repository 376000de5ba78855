"""Spherical LiDAR range grid about the robot base origin (torch, batched over worlds).

Hits are binned by their direction seen from the base origin (not from the sensor, which sits at
``lidar_pattern.MOUNT_POS_BASE_M``):

* elevation ``asin(z / r)`` in [-5, 55) deg, 30 rows of 2 deg; row 0 is the lowest band [-5, -3) deg;
* azimuth ``atan2(y, x)`` in [-180, 180) deg, 180 columns of 2 deg; column k spans
  [-180 + 2k, -178 + 2k) deg (an azimuth of exactly +180 deg wraps to column 0);
* bin index ``floor((angle - min) / 2 deg)``; each cell holds the smallest range r (m) of the points
  that fall in it, among those with r < max range; empty cells hold the max range (3 m).

Everything is one scatter over a flattened (world, row, column) index: O(N * P), no Python loop over
worlds or points.
"""

from __future__ import annotations

import math

import torch

BIN_DEG = 2.0
ELEVATION_MIN_DEG = -5.0
ELEVATION_MAX_DEG = 55.0
AZIMUTH_MIN_DEG = -180.0
AZIMUTH_MAX_DEG = 180.0
NUM_ELEVATION_BINS = round((ELEVATION_MAX_DEG - ELEVATION_MIN_DEG) / BIN_DEG)  # 30
NUM_AZIMUTH_BINS = round((AZIMUTH_MAX_DEG - AZIMUTH_MIN_DEG) / BIN_DEG)  # 180
GRID_SHAPE = (NUM_ELEVATION_BINS, NUM_AZIMUTH_BINS)
MAX_RANGE_M = 3.0


def bin_points(points_base: torch.Tensor, valid: torch.Tensor, max_range_m: float = MAX_RANGE_M) -> torch.Tensor:
    """Per-cell minimum range of points binned by elevation and azimuth about the base origin.

    Args:
        points_base: (N, P, 3) hit points in the base frame, m (x forward, y left, z up).
        valid: (N, P) bool; False entries are ignored (misses, padding).
        max_range_m: points with r >= max_range_m are ignored; empty cells get this value, m.

    Returns:
        (N, 30, 180) range grid, m, dtype of ``points_base`` (float), on its device. Row i spans
        elevation [-5 + 2i, -3 + 2i) deg, column k azimuth [-180 + 2k, -178 + 2k) deg.
        Points at the origin (r = 0), non-finite points and points outside the elevation band are
        ignored.
    """
    if points_base.ndim != 3 or points_base.shape[-1] != 3:
        raise ValueError(f"points_base must be (N, P, 3), got {tuple(points_base.shape)}")
    if valid.shape != points_base.shape[:2]:
        raise ValueError(f"valid must be {tuple(points_base.shape[:2])}, got {tuple(valid.shape)}")
    if not points_base.is_floating_point():
        points_base = points_base.float()
    n, p, _ = points_base.shape
    cells = NUM_ELEVATION_BINS * NUM_AZIMUTH_BINS

    x, y, z = points_base.unbind(-1)
    r = torch.linalg.vector_norm(points_base, dim=-1)
    safe_r = torch.where(r > 0, r, torch.ones_like(r))
    elev_deg = torch.rad2deg(torch.asin(torch.clamp(z / safe_r, -1.0, 1.0)))
    azim_deg = torch.rad2deg(torch.atan2(y, x))
    row = torch.floor((elev_deg - ELEVATION_MIN_DEG) / BIN_DEG)
    col = torch.floor((azim_deg - AZIMUTH_MIN_DEG) / BIN_DEG)
    keep = (valid.to(torch.bool) & torch.isfinite(r) & (r > 0) & (r < max_range_m)
            & (row >= 0) & (row < NUM_ELEVATION_BINS))
    row = torch.where(keep, row, torch.zeros_like(row)).long()
    # atan2 gives (-180, 180]; +180 deg (and float rounding just below it) belongs to column 0.
    col = torch.where(keep, col, torch.zeros_like(col)).long().remainder(NUM_AZIMUTH_BINS)

    world = torch.arange(n, device=points_base.device).unsqueeze(1).expand(n, p)
    flat = world * cells + row * NUM_AZIMUTH_BINS + col
    dump = n * cells  # one extra cell collects every dropped point
    flat = torch.where(keep, flat, torch.full_like(flat, dump)).reshape(-1)
    values = torch.where(keep, r, torch.full_like(r, max_range_m)).reshape(-1)

    grid = torch.full((n * cells + 1,), max_range_m, dtype=points_base.dtype, device=points_base.device)
    grid.scatter_reduce_(0, flat, values, reduce="amin", include_self=True)
    return grid[:dump].reshape(n, NUM_ELEVATION_BINS, NUM_AZIMUTH_BINS)


def hit_points_base(origin_base: torch.Tensor, directions_base: torch.Tensor,
                    distance_m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Hit points of rays cast from the sensor: origin + distance * direction.

    Args:
        origin_base: (3,) ray origin shared by all worlds, or (N, 3) one per world, base frame, m.
        directions_base: (N, P, 3) ray directions in the base frame (unit vectors, so that distance
            is in m).
        distance_m: (N, P) distance along each ray, m; a negative value (MuJoCo's -1) or inf/NaN
            means the ray hit nothing.

    Returns:
        points: (N, P, 3) hit points in the base frame, m; misses are set to the origin.
        valid: (N, P) bool, False for misses.
    """
    origin_base = torch.as_tensor(origin_base, dtype=directions_base.dtype, device=directions_base.device)
    if origin_base.shape == (3,):
        origin = origin_base.view(1, 1, 3)
    elif origin_base.ndim == 2 and origin_base.shape == (directions_base.shape[0], 3):
        origin = origin_base.unsqueeze(1)
    else:
        raise ValueError(f"origin_base must be (3,) or (N, 3), got {tuple(origin_base.shape)}")
    distance_m = distance_m.to(directions_base.dtype)
    valid = torch.isfinite(distance_m) & (distance_m >= 0)
    d = torch.where(valid, distance_m, torch.zeros_like(distance_m))
    return origin + d.unsqueeze(-1) * directions_base, valid


def bin_fov_rows(elevation_range_deg: tuple[float, float]) -> range:
    """Grid rows that intersect an elevation interval [lo, hi] deg (e.g. the sensor's field)."""
    lo, hi = elevation_range_deg
    first = max(0, math.floor((lo - ELEVATION_MIN_DEG) / BIN_DEG))
    last = min(NUM_ELEVATION_BINS, math.ceil((hi - ELEVATION_MIN_DEG) / BIN_DEG))
    return range(first, last)
