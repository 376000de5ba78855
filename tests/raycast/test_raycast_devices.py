"""The warp ray kernels on CUDA agree with references that need no GPU (runs where a CUDA device is present):
the ray fan with the pure-torch fan on the CPU, the LiDAR with MuJoCo's mj_multiRay."""

import math

import mujoco
import numpy as np
import pytest
import torch

pytest.importorskip("warp")
if not torch.cuda.is_available():
    pytest.skip("no CUDA device here; the CPU kernels are covered by the other raycast tests", allow_module_level=True)

from reasan.raycast.fan import cast_fan, fan_origins_w  # noqa: E402
from reasan.raycast.fan_torch import cast_fan_single_origin  # noqa: E402
from reasan.raycast.lidar import LIDAR_MISS_M, cast_lidar  # noqa: E402
from reasan.raycast.lidar_pattern import MOUNT_POS_BASE_M, cached_pattern, directions_sensor_frame, pattern_frame  # noqa: E402


def scene(n=64, k=40):
    gen = torch.Generator().manual_seed(0)
    r = lambda *s: torch.rand(*s, generator=gen)  # noqa: E731
    kind = (r(n, k) < 0.5).int()
    half = 0.1 + 0.4 * r(n, k, 2)
    half[..., 1] = torch.where(kind == 0, half[..., 0], half[..., 1])  # cylinders: one radius
    return kind, r(n, k, 2) * 10 - 5, half, r(n, k) * math.tau, 0.5 + r(n, k), r(n, k, 2)


@pytest.mark.parametrize("device", ["cuda", "cuda:0", torch.device("cuda")])
def test_fan_on_cuda_matches_the_torch_fan(device):
    kind, center, half, yaw, height, vel = scene()
    base = torch.zeros(64, 3)
    base[:, :2] = torch.randn(64, 2, generator=torch.Generator().manual_seed(1))
    base[:, 2] = 0.3
    heading = torch.linspace(-3.0, 3.0, 64)
    ref = cast_fan_single_origin(base, heading, kind, center, half, yaw, height, vel)
    cuda = lambda t: t.to(device)  # noqa: E731
    got = cast_fan(fan_origins_w(cuda(base), cuda(heading)), cuda(heading), *map(cuda, (kind, center, half, yaw, height, vel)),
                   reference_w=cuda(base))
    assert got.distance_m.is_cuda
    diff = (got.distance_m.cpu().clamp(max=10.0) - ref.distance_m.clamp(max=10.0)).abs()
    bad = (diff > 1e-4).nonzero()
    assert bad.numel() == 0, (f"{len(bad)} of {diff.numel()} rays differ (max {float(diff.max()):.4g} m); first (world, "
                              f"layer, ray): {bad[:5].tolist()}, cuda {got.distance_m.cpu()[tuple(bad[0])]:.4f} m, "
                              f"torch {ref.distance_m[tuple(bad[0])]:.4f} m")
    assert torch.equal(got.obstacle_id.cpu(), ref.obstacle_id)
    assert bool((ref.obstacle_id >= 0).any()) and bool((ref.obstacle_id < 0).any())


def test_lidar_on_cuda_matches_mj_multiray(mujoco_scene):
    kind, center, half, yaw, height, _ = scene(n=1)
    model, data = mujoco_scene(kind[0].numpy(), center[0].numpy(), half[0].numpy(), yaw[0].numpy(), height[0].numpy(),
                               floor=True)
    dirs = directions_sensor_frame(torch.as_tensor(pattern_frame(cached_pattern(), 0)))
    base = torch.tensor([[0.2, -0.1, 0.3]])
    quat = torch.tensor([[math.cos(0.3), 0.0, 0.0, math.sin(0.3)]])
    out = cast_lidar(base.cuda(), quat.cuda(), MOUNT_POS_BASE_M, dirs.cuda(), *(t.cuda() for t in (kind, center, half, yaw,
                                                                                                    height)))
    out = out[0].cpu().double().numpy()
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, quat[0].double().numpy())
    rot = rot.reshape(3, 3)
    origin = base[0].double().numpy() + rot @ np.array(MOUNT_POS_BASE_M)
    vec = (dirs.double().numpy() @ rot.T).reshape(-1)
    n = dirs.shape[0]
    dist, geomid = np.zeros(n), np.zeros(n, np.int32)
    mujoco.mj_multiRay(model, data, origin, vec, None, 1, -1, geomid, dist, None, n, mujoco.mjMAXVAL)
    miss = geomid < 0
    assert np.allclose(out[miss], LIDAR_MISS_M)
    near = ~miss & (dist < 10.0)
    assert near.sum() > 100
    assert np.abs(out[near] - dist[near]).max() < 1e-4
