"""The synthetic Mid-360 scan pattern: shape, groups of four channels, azimuth steps, field, coverage."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from reasan.raycast.lidar_grid import bin_fov_rows, bin_points
from reasan.raycast.lidar_pattern import (
    AZIMUTH_STEP_DEG,
    ELEVATION_RANGE_DEG,
    GROUPS_PER_REVOLUTION,
    NUM_CHANNELS,
    POINTS_PER_S,
    RAYS_PER_FRAME,
    REVOLUTION_OFFSET_DEG,
    VENDOR_START_ZENITH_DEG,
    cached_pattern,
    directions_sensor_frame,
    firing_times_s,
    make_pattern,
    pattern_frame,
)


def _wrap_deg(a):
    return (a + 180.0) % 360.0 - 180.0


def test_shape_dtype_and_cache():
    p = make_pattern(1000)
    assert p.shape == (1000, 2) and p.dtype == np.float32
    assert make_pattern(1001).shape == (1001, 2)  # trailing partial group
    assert make_pattern(0).shape == (0, 2)
    table = cached_pattern()
    assert table.shape == (600_000, 2) and table.dtype == np.float32
    assert cached_pattern() is table and not table.flags.writeable
    np.testing.assert_array_equal(table[:1000], p)
    with pytest.raises(ValueError):
        make_pattern(-1)


def test_deterministic_given_seed():
    a, b = make_pattern(20_000, seed=3), make_pattern(20_000, seed=3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, make_pattern(20_000, seed=4))


def test_groups_of_four_share_time_and_azimuth_with_channels_a_few_degrees_apart():
    p = cached_pattern().astype(np.float64)
    t = firing_times_s(len(p)).reshape(-1, NUM_CHANNELS)
    assert np.all(t == t[:, :1])
    np.testing.assert_allclose(t[1, 0] - t[0, 0], NUM_CHANNELS / POINTS_PER_S)
    groups = np.rad2deg(p).reshape(-1, NUM_CHANNELS, 2)
    assert np.all(groups[:, :, 0] == groups[:, :1, 0])  # one azimuth per group
    gaps = groups[:, :-1, 1] - groups[:, 1:, 1]  # channel c is above channel c + 1
    assert gaps.min() >= 1.0 and gaps.max() <= 5.0
    # The first group reproduces the vendor table's zenith spacings (shifted 0.2 deg into the field).
    np.testing.assert_allclose(90.0 - groups[0, :, 1], VENDOR_START_ZENITH_DEG, atol=0.35)


def test_azimuth_steps_about_minus_1_2_deg_per_group_and_revolutions_do_not_repeat():
    az = np.rad2deg(cached_pattern()[::NUM_CHANNELS, 0].astype(np.float64))
    steps = _wrap_deg(np.diff(az))
    assert -1.35 < steps.min() and steps.max() < -1.05  # -1.2025 deg plus the azimuth jitter
    assert np.median(steps) == pytest.approx(-1.2, abs=0.01)
    assert steps.mean() == pytest.approx(AZIMUTH_STEP_DEG, abs=1e-3)
    assert AZIMUTH_STEP_DEG == pytest.approx(-1.2, abs=0.01)
    # One revolution = 300 groups = 1 200 samples = 6 ms, landing 0.74 deg (not a whole step) further.
    per_rev = _wrap_deg(az[GROUPS_PER_REVOLUTION:] - az[:-GROUPS_PER_REVOLUTION])
    assert per_rev.mean() == pytest.approx(-REVOLUTION_OFFSET_DEG, abs=0.01)
    assert 0.5 < REVOLUTION_OFFSET_DEG < 1.0
    assert GROUPS_PER_REVOLUTION * NUM_CHANNELS / POINTS_PER_S == pytest.approx(0.006)


def test_angles_stay_in_field():
    p = cached_pattern().astype(np.float64)
    assert p[:, 0].min() >= -math.pi and p[:, 0].max() < math.pi
    lo, hi = (math.radians(v) for v in ELEVATION_RANGE_DEG)
    assert p[:, 1].min() >= lo and p[:, 1].max() <= hi


def test_band_covers_whole_field_within_first_50k_samples():
    el = np.rad2deg(cached_pattern()[:50_000, 1].astype(np.float64))
    assert el.min() < ELEVATION_RANGE_DEG[0] + 0.5 and el.max() > ELEVATION_RANGE_DEG[1] - 0.5
    # ...but not within one frame: the band drifts slowly.
    first = np.rad2deg(cached_pattern()[:RAYS_PER_FRAME, 1].astype(np.float64))
    assert first.max() - first.min() < 20.0


def _coverage(num_frames: int, start: int = 0) -> float:
    az_el = np.concatenate([pattern_frame(cached_pattern(), start + k) for k in range(num_frames)])
    dirs = torch.from_numpy(directions_sensor_frame(az_el)).unsqueeze(0)  # unit range: far field
    grid = bin_points(dirs, torch.ones(dirs.shape[:2], dtype=torch.bool))[0]
    rows = bin_fov_rows((-5.0, ELEVATION_RANGE_DEG[1]))
    return (grid[rows.start:rows.stop] < 3.0).double().mean().item()


def test_coverage_fills_in_over_frames():
    c1, c5, c25 = _coverage(1), _coverage(5), _coverage(25)
    assert 0.0 < c1 < c5 < c25
    assert c25 > 0.90
    # Same picture from another start frame (the table has no special frame 0).
    assert _coverage(25, start=37) > 0.90


def test_pattern_frame_slides_and_wraps():
    table = cached_pattern()
    np.testing.assert_array_equal(pattern_frame(table, 0), table[:RAYS_PER_FRAME])
    np.testing.assert_array_equal(pattern_frame(table, 3), table[3 * RAYS_PER_FRAME:4 * RAYS_PER_FRAME])
    frames = len(table) // RAYS_PER_FRAME  # 100
    np.testing.assert_array_equal(pattern_frame(table, frames), pattern_frame(table, 0))
    np.testing.assert_array_equal(pattern_frame(table, -1), table[-RAYS_PER_FRAME:])
    short = make_pattern(10_000)
    np.testing.assert_array_equal(pattern_frame(short, 1), np.concatenate([short[6000:], short[:2000]]))
    assert pattern_frame(short, 5, rays_per_frame=7).shape == (7, 2)


def test_directions_are_unit_vectors_matching_az_el():
    d = directions_sensor_frame(cached_pattern()[:50_000])
    assert d.shape == (50_000, 3) and d.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0, atol=1e-6)
    s2 = math.sqrt(0.5)
    cases = {  # (az, el) rad -> (x, y, z): x forward, y left, z up
        (0.0, 0.0): (1, 0, 0),
        (math.pi / 2, 0.0): (0, 1, 0),
        (-math.pi / 2, 0.0): (0, -1, 0),
        (-math.pi, 0.0): (-1, 0, 0),
        (0.0, math.pi / 2): (0, 0, 1),
        (math.pi / 4, 0.0): (s2, s2, 0),
        (0.0, -math.pi / 4): (s2, 0, -s2),
        (math.pi / 2, math.pi / 6): (0, math.sqrt(3) / 2, 0.5),
    }
    az_el = np.array(list(cases), dtype=np.float64)
    expected = np.array(list(cases.values()), dtype=np.float64)
    np.testing.assert_allclose(directions_sensor_frame(az_el), expected, atol=1e-12)
    t = directions_sensor_frame(torch.from_numpy(az_el).reshape(2, 4, 2))
    assert isinstance(t, torch.Tensor) and t.shape == (2, 4, 3) and t.dtype == torch.float64
    np.testing.assert_allclose(t.reshape(-1, 3).numpy(), expected, atol=1e-12)
