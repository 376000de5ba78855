"""Spherical binning of LiDAR hits into the 30 x 180 range grid."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from reasan.raycast.lidar_grid import (
    GRID_SHAPE,
    MAX_RANGE_M,
    bin_fov_rows,
    bin_points,
    hit_points_base,
)
from reasan.raycast.lidar_pattern import MOUNT_POS_BASE_M, directions_sensor_frame, make_pattern


def _point(az_deg: float, el_deg: float, r: float) -> list[float]:
    az, el = math.radians(az_deg), math.radians(el_deg)
    return [r * math.cos(el) * math.cos(az), r * math.cos(el) * math.sin(az), r * math.sin(el)]


def _grid(points, valid=None, **kw):
    pts = torch.tensor(points, dtype=torch.float32)
    if pts.ndim == 2:
        pts = pts.unsqueeze(0)
    if valid is None:
        valid = torch.ones(pts.shape[:2], dtype=torch.bool)
    return bin_points(pts, torch.as_tensor(valid).reshape(pts.shape[:2]), **kw)


def test_grid_shape_and_empty_cells():
    g = bin_points(torch.zeros(2, 0, 3), torch.zeros(2, 0, dtype=torch.bool))
    assert g.shape == (2, *GRID_SHAPE) == (2, 30, 180)
    assert torch.all(g == 3.0)
    g = bin_points(torch.zeros(1, 0, 3), torch.zeros(1, 0, dtype=torch.bool), max_range_m=5.0)
    assert torch.all(g == 5.0)


@pytest.mark.parametrize(
    "az_deg, el_deg, row, col",
    [
        (1.0, 0.0, 2, 90),        # the brief's example: floor((0 + 5) / 2), floor((1 + 180) / 2)
        (-1.0, 0.0, 2, 89),
        (-179.0, -4.0, 0, 0),     # lowest band, first column
        (179.0, 54.0, 29, 179),   # highest band, last column
        (180.0, 10.0, 7, 0),      # +180 deg is -180 deg: column 0
        (90.5, 31.0, 18, 135),
        (-45.0, -3.5, 0, 67),
    ],
)
def test_hand_placed_points_land_in_the_right_cell(az_deg, el_deg, row, col):
    g = _grid([_point(az_deg, el_deg, 1.25)])[0]
    assert g[row, col].item() == pytest.approx(1.25)
    assert (g < MAX_RANGE_M).sum().item() == 1


def test_points_outside_elevation_band_are_ignored():
    g = _grid([_point(0.0, -6.0, 1.0), _point(0.0, 56.0, 1.0), _point(0.0, 89.0, 1.0), [0.0, 0.0, 0.0]])
    assert torch.all(g == MAX_RANGE_M)


def test_per_cell_minimum_wins():
    pts = [_point(10.1, 19.2, 2.0), _point(11.9, 20.8, 1.5), _point(10.5, 20.0, 2.5)]  # cell [19, 21) x [10, 12)
    for order in ([0, 1, 2], [2, 1, 0], [1, 0, 2]):
        g = _grid([pts[i] for i in order])[0]
        assert g[12, 95].item() == pytest.approx(1.5)
        assert (g < MAX_RANGE_M).sum().item() == 1


def test_far_and_invalid_points_are_ignored():
    pts = [_point(0.0, 0.0, 3.0), _point(5.0, 0.0, 3.5), _point(20.0, 10.0, 1.0), _point(40.0, 10.0, 2.9)]
    g = _grid(pts, valid=[True, True, False, True])[0]
    assert (g < MAX_RANGE_M).sum().item() == 1
    assert g[7, 110].item() == pytest.approx(2.9)
    g = _grid(pts[:2] + [[float("nan"), 0.0, 0.0], [float("inf"), 1.0, 0.0]])[0]
    assert torch.all(g == MAX_RANGE_M)
    g = _grid(pts, max_range_m=4.0)[0]  # a longer max range keeps the 3.0 and 3.5 m points
    assert g[2, 90].item() == pytest.approx(3.0) and g[2, 92].item() == pytest.approx(3.5)
    assert g[2, 0].item() == 4.0


def test_worlds_are_independent():
    pts = torch.zeros(3, 2, 3)
    pts[1, 0] = torch.tensor(_point(1.0, 0.0, 1.0))
    pts[1, 1] = torch.tensor(_point(-100.0, 40.0, 0.5))
    pts[2, 0] = torch.tensor(_point(1.0, 0.0, 2.0))
    valid = torch.tensor([[False, False], [True, True], [True, False]])
    g = bin_points(pts, valid)
    assert torch.all(g[0] == MAX_RANGE_M)
    assert g[1, 2, 90].item() == pytest.approx(1.0) and g[1, 22, 40].item() == pytest.approx(0.5)
    assert g[2, 2, 90].item() == pytest.approx(2.0) and (g[2] < MAX_RANGE_M).sum().item() == 1
    torch.testing.assert_close(g[2:], bin_points(pts[2:], valid[2:]))


def _naive(points: np.ndarray, valid: np.ndarray, max_range: float) -> np.ndarray:
    n, p, _ = points.shape
    out = np.full((n, 30, 180), max_range)
    for w in range(n):
        for i in range(p):
            x, y, z = points[w, i]
            r = math.sqrt(x * x + y * y + z * z)
            if not valid[w, i] or not (0 < r < max_range):
                continue
            row = math.floor((math.degrees(math.asin(z / r)) + 5.0) / 2.0)
            col = math.floor((math.degrees(math.atan2(y, x)) + 180.0) / 2.0) % 180
            if 0 <= row < 30:
                out[w, row, col] = min(out[w, row, col], r)
    return out


def test_vectorised_matches_naive_loop_on_random_points():
    gen = torch.Generator().manual_seed(0)
    n, p = 3, 600
    dirs = torch.nn.functional.normalize(torch.randn(n, p, 3, generator=gen, dtype=torch.float64), dim=-1)
    dirs[..., 2] = dirs[..., 2].abs() * 0.6 - 0.1  # mostly inside the band
    pts = dirs * torch.rand(n, p, 1, generator=gen, dtype=torch.float64) * 4.0
    pts[:, :40] = pts[:, 40:80]  # repeated cells exercise the minimum
    pts[:, :40] *= 0.9
    valid = torch.rand(n, p, generator=gen) < 0.8
    got = bin_points(pts, valid)
    assert got.dtype == torch.float64
    want = _naive(pts.numpy(), valid.numpy(), 3.0)
    np.testing.assert_allclose(got.numpy(), want, rtol=0, atol=1e-12)
    assert (want < 3.0).sum() > 500


def test_hit_points_base_and_miss_mask():
    dirs = torch.tensor([[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
                         [[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]])
    dist = torch.tensor([[2.0, -1.0, float("inf")], [0.135, 1.0, float("nan")]])
    origin = torch.tensor(MOUNT_POS_BASE_M)
    pts, valid = hit_points_base(origin, dirs, dist)
    assert pts.shape == (2, 3, 3) and valid.dtype == torch.bool
    assert valid.tolist() == [[True, False, False], [True, True, False]]
    torch.testing.assert_close(pts[0, 0], torch.tensor([2.249, 0.0, 0.135]))
    torch.testing.assert_close(pts[1, 0], torch.tensor([0.249, 0.0, 0.0]))
    torch.testing.assert_close(pts[0, 1], origin)  # misses sit at the origin
    assert torch.isfinite(pts).all()
    per_world = torch.tensor([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]])
    pts2, _ = hit_points_base(per_world, dirs, dist)
    torch.testing.assert_close(pts2[1, 1], torch.tensor([2.0, 2.0, 3.0]))
    torch.testing.assert_close(pts2[0, 0], torch.tensor([2.0, 0.0, 0.0]))
    with pytest.raises(ValueError):
        hit_points_base(torch.zeros(3, 3), dirs, dist)


def test_wall_seen_from_the_mount_is_binned_about_the_base_origin():
    """End to end: pattern rays from the sensor hit a wall at x = 2 m; cells hold base-origin ranges."""
    dirs = torch.from_numpy(directions_sensor_frame(make_pattern(6000))).unsqueeze(0)
    origin = torch.tensor(MOUNT_POS_BASE_M)
    dist = torch.where(dirs[..., 0] > 1e-6, (2.0 - origin[0]) / dirs[..., 0], torch.tensor(-1.0))
    pts, valid = hit_points_base(origin, dirs, dist)
    torch.testing.assert_close(pts[..., 0][valid], torch.full_like(pts[..., 0][valid], 2.0))
    g = bin_points(pts, valid)[0]
    hit = g < 3.0
    assert hit.sum() > 50
    r = torch.linalg.vector_norm(pts, dim=-1)[valid & (torch.linalg.vector_norm(pts, dim=-1) < 3.0)]
    assert g[hit].min().item() == pytest.approx(r.min().item())
    assert g[hit].min().item() >= 2.0 - 1e-6  # nothing closer than the wall
    assert not hit[:, 45].any() and not hit[:, 134].any()  # columns around -90 and +90 deg see no wall


def test_fov_rows():
    assert bin_fov_rows((-5.0, 52.0)) == range(0, 29)
    assert bin_fov_rows((-7.0, 60.0)) == range(0, 30)
    assert bin_fov_rows((0.0, 10.0)) == range(2, 8)
