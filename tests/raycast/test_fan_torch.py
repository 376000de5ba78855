"""The torch single-origin fan agrees with the general warp kernel."""

import torch

from reasan.raycast.fan import cast_fan, fan_origins_w
from reasan.raycast.fan_torch import cast_fan_single_origin
from reasan.scene.layouts import softchase_static


def test_matches_warp_kernel_on_softchase_tiles():
    lay = softchase_static(8, seed=3, max_static=100)
    n, k = lay.kind.shape
    gen = torch.Generator().manual_seed(0)
    pos = torch.zeros(n, 3)
    pos[:, :2] = torch.randn(n, 2, generator=gen) * 2.0
    pos[:, 2] = 0.3
    yaw = torch.rand(n, generator=gen) * 6.0
    vel = torch.randn(n, k, 2, generator=gen)
    args = (lay.kind, lay.center_xy_m, lay.half_extent_m, lay.yaw_rad, lay.height_m, vel)
    ref = cast_fan(fan_origins_w(pos, yaw), yaw, *args, reference_w=pos)
    got = cast_fan_single_origin(pos, yaw, *args)
    assert got.distance_m.shape == ref.distance_m.shape == (n, 3, 180)
    assert torch.allclose(got.distance_m.clamp(max=10.0), ref.distance_m.clamp(max=10.0), atol=1e-4)
    assert torch.equal(got.obstacle_id, ref.obstacle_id)
    assert torch.allclose(got.obstacle_vel_xy, ref.obstacle_vel_xy)
    assert bool((ref.obstacle_id >= 0).any()) and bool((ref.obstacle_id < 0).any())


def test_layer_above_a_low_box_misses_it():
    kind = torch.tensor([[1]], dtype=torch.int8)
    center, half = torch.tensor([[[1.0, 0.0]]]), torch.tensor([[[0.2, 0.2]]])
    hits = cast_fan_single_origin(torch.tensor([[0.0, 0.0, 0.3]]), torch.zeros(1), kind, center, half,
                                  torch.zeros(1, 1), torch.tensor([[0.45]]), torch.zeros(1, 1, 2))
    forward = hits.distance_m[0, :, 90]  # ray 90 points along +x
    assert abs(float(forward[0]) - 0.8) < 1e-5 and abs(float(forward[1]) - (0.8 ** 2 + 0.1 ** 2) ** 0.5) < 1e-5
    assert int(hits.obstacle_id[0, 2, 90]) == -1  # the 0.5 m layer passes over the 0.45 m box
