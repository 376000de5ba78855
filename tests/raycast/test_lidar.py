"""3-D LiDAR casting against MuJoCo's mj_multiRay: ground plane, tilted base, rays from inside boxes."""

import math

import mujoco
import numpy as np
import pytest
import torch

pytest.importorskip("warp")

from reasan.raycast.lidar import LIDAR_MISS_M, cast_lidar  # noqa: E402

MOUNT = (0.249, 0.0, 0.135)
MAX_RANGE_M = 10.0


def quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def test_lidar_matches_mj_multiray_on_12000_rays(mujoco_scene):
    rng = np.random.default_rng(0)
    k = 30
    kind = rng.integers(0, 2, k)
    center = rng.uniform(-3, 3, (k, 2))
    half = np.where(kind[:, None] == 0, rng.uniform(0.1, 0.4, (k, 1)).repeat(2, 1), rng.uniform(0.1, 0.6, (k, 2)))
    yaw = np.where(kind == 1, rng.uniform(-math.pi, math.pi, k), 0.0)
    height = rng.uniform(0.3, 1.5, k)
    model, data = mujoco_scene(kind, center, half, yaw, height, floor=True)
    geoms = lambda a: torch.as_tensor(a, dtype=torch.float32)[None]  # noqa: E731
    dirs = rng.normal(size=(6000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    checked = hits = 0
    for trial in range(2):
        base = np.array([*rng.uniform(-1, 1, 2), 0.3])
        if trial == 1:  # put the sensor inside a box
            box = int(np.flatnonzero(kind == 1)[0])
            base = np.array([center[box, 0] - MOUNT[0], center[box, 1], 0.1])
            height[box] = 1.0
            model, data = mujoco_scene(kind, center, half, yaw, height, floor=True)
        tilt = [math.cos(0.1), math.sin(0.1), 0, 0]
        heading = [math.cos(0.4), 0, 0, math.sin(0.4)]
        quat = quat_mul(heading, tilt) if trial == 0 else np.array([1.0, 0, 0, 0])
        out = cast_lidar(torch.tensor(base, dtype=torch.float32)[None], torch.tensor(quat, dtype=torch.float32)[None],
                         MOUNT, torch.as_tensor(dirs, dtype=torch.float32), geoms(kind).int(), geoms(center),
                         geoms(half), geoms(yaw), geoms(height))[0].double().numpy()
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, quat)
        rot = rot.reshape(3, 3)
        origin = base + rot @ np.array(MOUNT)
        vec = (dirs @ rot.T).reshape(-1)
        dist, geomid = np.zeros(6000), np.zeros(6000, np.int32)
        mujoco.mj_multiRay(model, data, origin, vec, None, 1, -1, geomid, dist, None, 6000, mujoco.mjMAXVAL)
        miss = geomid < 0
        assert np.allclose(out[miss], LIDAR_MISS_M)
        # the kernel is float32: compare within the 10 m the sensor pipeline keeps (far grazing ground hits
        # lose absolute precision), and require the far ones to agree in relative terms
        near = ~miss & (dist < MAX_RANGE_M)
        assert np.abs(out[near] - dist[near]).max() < 1e-4
        assert np.abs(out[~miss] / dist[~miss] - 1.0).max() < 1e-5
        checked += 6000
        hits += int(near.sum())
    assert checked >= 12000 and 1000 < hits < checked


def test_ground_only_range_is_height_over_sine():
    dirs = torch.tensor([[math.cos(-0.3), 0.0, math.sin(-0.3)], [1.0, 0.0, 0.0]])
    none = torch.full((1, 1), -1, dtype=torch.int32)
    zeros2, zeros1 = torch.zeros(1, 1, 2), torch.zeros(1, 1)
    out = cast_lidar(torch.tensor([[0.0, 0.0, 0.3]]), torch.tensor([[1.0, 0, 0, 0]]), MOUNT, dirs, none, zeros2,
                     zeros2, zeros1, zeros1)
    assert abs(float(out[0, 0]) - (0.3 + MOUNT[2]) / math.sin(0.3)) < 1e-4
    assert float(out[0, 1]) == LIDAR_MISS_M


def test_noisy_ranges_clip_misses_and_stay_within_noise():
    from reasan.raycast.lidar import noisy_ranges

    raw = torch.tensor([[0.5, 2.0, LIDAR_MISS_M]])
    out = noisy_ranges(raw, noise_m=0.1, max_range_m=10.0, generator=torch.Generator().manual_seed(0))
    assert float((out - torch.tensor([[0.5, 2.0, 10.0]])).abs().max()) <= 0.1
