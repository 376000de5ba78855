"""The ray kernels give the same result on CUDA as on CPU (runs where a CUDA device is present)."""

import math

import pytest
import torch

pytest.importorskip("warp")
if not torch.cuda.is_available():
    pytest.skip("no CUDA device here; the CPU kernels are covered by the other raycast tests", allow_module_level=True)

from reasan.raycast.fan import cast_fan, fan_origins_w  # noqa: E402
from reasan.raycast.lidar import cast_lidar  # noqa: E402
from reasan.raycast.lidar_pattern import MOUNT_POS_BASE_M, cached_pattern, directions_sensor_frame, pattern_frame  # noqa: E402


def scene(device, n=64, k=40):
    gen = torch.Generator().manual_seed(0)
    r = lambda *s: torch.rand(*s, generator=gen)  # noqa: E731
    tensors = ((r(n, k) < 0.5).int(), r(n, k, 2) * 10 - 5, 0.1 + 0.4 * r(n, k, 2), r(n, k) * math.tau, 0.5 + r(n, k),
               r(n, k, 2))
    return [t.to(device) for t in tensors]


def test_fan_and_lidar_agree_across_devices():
    out = {}
    for dev in ("cpu", "cuda"):
        kind, center, half, yaw, height, vel = scene(dev)
        base = torch.zeros(64, 3, device=dev)
        base[:, 2] = 0.3
        quat = torch.zeros(64, 4, device=dev)
        quat[:, 0] = 1.0
        fan = cast_fan(fan_origins_w(base, torch.zeros(64, device=dev)), torch.zeros(64, device=dev), kind, center,
                       half, yaw, height, vel, reference_w=base)
        dirs = directions_sensor_frame(torch.as_tensor(pattern_frame(cached_pattern(), 0))).to(dev)
        lidar = cast_lidar(base, quat, MOUNT_POS_BASE_M, dirs, kind, center, half, yaw, height)
        out[dev] = (fan.distance_m.cpu(), fan.obstacle_id.cpu(), lidar.cpu())
    assert torch.allclose(out["cpu"][0], out["cuda"][0], atol=1e-4)
    assert torch.equal(out["cpu"][1], out["cuda"][1])
    assert torch.allclose(out["cpu"][2], out["cuda"][2], atol=1e-4)
