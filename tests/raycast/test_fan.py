"""The ray fan against MuJoCo's own mj_multiRay on the same obstacles, and its ids and velocities."""

import math

import mujoco
import numpy as np
import pytest
import torch

pytest.importorskip("warp")

from reasan.raycast.fan import (MISS_DISTANCE_M, cast_fan, fan_angles_rad, fan_origins_w,  # noqa: E402
                                normalized_rays)

TOL_M = 1e-4


def random_obstacles(rng: np.random.Generator, k: int):
    kind = rng.integers(0, 2, k)
    center = rng.uniform(-4.0, 4.0, (k, 2))
    half = np.where(kind[:, None] == 0, rng.uniform(0.1, 0.5, (k, 1)).repeat(2, 1), rng.uniform(0.1, 0.8, (k, 2)))
    yaw = np.where(kind == 1, rng.uniform(-math.pi, math.pi, k), 0.0)
    height = rng.uniform(0.3, 1.5, k)
    return kind, center, half, yaw, height


def as_batch(*arrays):
    return [torch.as_tensor(a, dtype=torch.float32)[None] for a in arrays]


def test_fan_matches_mj_multiray_on_10800_rays(mujoco_scene):
    rng = np.random.default_rng(0)
    kind, center, half, yaw, height = random_obstacles(rng, 40)
    model, data = mujoco_scene(kind, center, half, yaw, height)
    num_origins = 60
    origins = np.column_stack([rng.uniform(-5, 5, (num_origins, 2)), rng.uniform(0.05, 1.6, num_origins)])
    origins[:5, :2] = center[kind == 1][:5]  # some rays start inside a box
    origins[:5, 2] = 0.1
    base_yaw = float(rng.uniform(-math.pi, math.pi))
    kt, ct, ht, yt, zt = as_batch(kind, center, half, yaw, height)
    hits = cast_fan(torch.as_tensor(origins, dtype=torch.float32)[None], torch.tensor([base_yaw]), kt.int(), ct, ht, yt,
                    zt, torch.zeros(1, 40, 2))
    headings = base_yaw + fan_angles_rad().double().numpy()
    vec = np.column_stack([np.cos(headings), np.sin(headings), np.zeros_like(headings)]).reshape(-1)
    n_miss = n_hit = 0
    for o in range(num_origins):
        dist = np.zeros(180)
        geomid = np.zeros(180, np.int32)
        mujoco.mj_multiRay(model, data, origins[o].astype(np.float64), vec, None, 1, -1, geomid, dist, None, 180,
                           mujoco.mjMAXVAL)
        ours = hits.distance_m[0, o].double().numpy()
        miss = geomid < 0
        n_miss += int(miss.sum())
        n_hit += int((~miss).sum())
        assert (hits.obstacle_id[0, o].numpy()[miss] == -1).all()
        assert np.allclose(ours[miss], MISS_DISTANCE_M)
        assert np.abs(ours[~miss] - dist[~miss]).max(initial=0.0) < TOL_M
        assert (hits.obstacle_id[0, o].numpy()[~miss] == geomid[~miss]).all()
    assert n_hit > 1000 and n_miss > 1000, "the sample must hold both hits and misses"


def test_moved_obstacles_agree_after_update(mujoco_scene):
    rng = np.random.default_rng(1)
    kind, center, half, yaw, height = random_obstacles(rng, 10)
    origin = torch.tensor([[[0.0, 0.0, 0.2]]])
    for shift in (0.0, 0.7):
        moved = center + shift
        model, data = mujoco_scene(kind, moved, half, yaw, height)
        kt, ct, ht, yt, zt = as_batch(kind, moved, half, yaw, height)
        hits = cast_fan(origin, torch.zeros(1), kt.int(), ct, ht, yt, zt, torch.zeros(1, 10, 2))
        headings = fan_angles_rad().double().numpy()
        vec = np.column_stack([np.cos(headings), np.sin(headings), np.zeros(180)]).reshape(-1)
        dist, geomid = np.zeros(180), np.zeros(180, np.int32)
        mujoco.mj_multiRay(model, data, np.array([0.0, 0.0, 0.2]), vec, None, 1, -1, geomid, dist, None, 180,
                           mujoco.mjMAXVAL)
        hit = geomid >= 0
        assert np.abs(hits.distance_m[0, 0].double().numpy()[hit] - dist[hit]).max(initial=0.0) < TOL_M


def test_hit_obstacle_velocity_and_layers():
    # world 0: a moving cylinder 2 m ahead (+x); world 1: a box to the left, 0.15 m tall (only the lowest layer hits)
    kind = torch.tensor([[0, -1], [1, -1]], dtype=torch.int32)
    center = torch.tensor([[[2.0, 0.0], [0, 0]], [[0.0, 1.5], [0, 0]]])
    half = torch.tensor([[[0.3, 0.3], [0, 0]], [[0.5, 0.2], [0, 0]]])
    height = torch.tensor([[1.0, 0.0], [0.35, 0.0]])
    vel = torch.tensor([[[-0.8, 0.3], [0, 0]], [[0.0, 0.0], [0, 0]]])
    base = torch.tensor([[0.0, 0.0, 0.2], [0.0, 0.0, 0.2]])
    origins = fan_origins_w(base, torch.zeros(2))
    hits = cast_fan(origins, torch.zeros(2), kind, center, half, torch.zeros(2, 2), height, vel, reference_w=base)
    forward, left = 90, 135
    assert hits.obstacle_id[0, :, forward].tolist() == [0, 0, 0]
    assert torch.allclose(hits.obstacle_vel_xy[0, 0, forward], vel[0, 0])
    assert abs(float(hits.distance_m[0, 0, forward]) - 1.7) < 1e-5
    # layer at +0.2 m: distance measured from the base origin, sqrt(1.7^2 + 0.2^2)
    assert abs(float(hits.distance_m[0, 2, forward]) - math.hypot(1.7, 0.2)) < 1e-5
    assert hits.obstacle_id[1, :, left].tolist() == [0, 0, -1]  # rays at 0.2, 0.3 m hit; 0.4 m passes over
    assert torch.allclose(hits.obstacle_vel_xy[1, 0, left], torch.zeros(2))
    rays = normalized_rays(hits.distance_m)
    assert rays.shape == (2, 180) and float(rays.max()) == 1.0
    assert abs(float(rays[0, forward]) - 1.7 / 3.0) < 1e-5


def test_fan_origins_follow_yaw():
    base = torch.tensor([[1.0, 2.0, 0.3]])
    origins = fan_origins_w(base, torch.tensor([math.pi / 2]), offsets_xy_m=((0.3, 0.0),), layer_heights_m=(0.0, 0.1))
    assert torch.allclose(origins[0], torch.tensor([[1.0, 2.3, 0.3], [1.0, 2.3, 0.4]]), atol=1e-6)


def test_normalized_ray_noise_is_bounded_and_seeded():
    dist = torch.full((2, 3, 180), 1.5)
    clean = normalized_rays(dist)
    noisy = normalized_rays(dist, noise=0.05, generator=torch.Generator().manual_seed(0))
    again = normalized_rays(dist, noise=0.05, generator=torch.Generator().manual_seed(0))
    assert torch.equal(noisy, again)
    assert float((noisy - clean).abs().max()) <= 0.05 and float((noisy - clean).abs().max()) > 0.01
