"""The torch single-origin fan: the culled (ray, obstacle) pairs give what testing every pair gives, and it agrees
with the general warp kernel."""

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


def _dense_reference(pos, yaw, kind, center, half, obst_yaw, height, vel):
    """Every ray against every obstacle with the module's own footprint arithmetic (the fan before it culled pairs):
    distances (N, 3, R), ids, velocities."""
    from reasan.raycast import fan_torch
    from reasan.raycast.fan import LAYER_HEIGHTS_M, MISS_DISTANCE_M, fan_angles_rad

    heading = yaw[:, None] + fan_angles_rad()[None, :]
    dx, dy = torch.cos(heading)[..., None], torch.sin(heading)[..., None]  # (N, R, 1)
    o = lambda t: t[:, None, :]  # noqa: E731  (N, K) -> (N, 1, K)
    px, py = o(pos[:, 0, None] - center[..., 0]), o(pos[:, 1, None] - center[..., 1])
    hx, hy = o(half[..., 0]), o(half[..., 1])
    cs, sn = torch.cos(o(obst_yaw)), torch.sin(o(obst_yaw))
    lx, ly = cs * px + sn * py, -sn * px + cs * py
    t = torch.where(o(kind.long()) == 1, fan_torch._box_hits(dx, dy, cs, sn, -hx - lx, hx - lx, -hy - ly, hy - ly),
                    fan_torch._cylinder_hits(dx, dy, px, py, hx * hx))
    t = torch.where(o(kind.long()) >= 0, t, 1e30)
    heights = torch.tensor(LAYER_HEIGHTS_M)
    z = pos[:, 2, None] + heights
    covers = (z[..., None] >= 0.0) & (z[..., None] <= height[:, None, :])  # (N, L, K)
    best, best_id = torch.where(covers[:, :, None, :], t[:, None], 1e30).min(dim=-1)
    miss = best >= 1e30
    dist = torch.where(miss, MISS_DISTANCE_M, torch.sqrt(best.square() + heights[None, :, None].square()))
    ids = torch.where(miss, -1, best_id).int()
    hit_vel = torch.gather(vel[:, None].expand(-1, 3, -1, -1), 2, best_id[..., None].expand(-1, -1, -1, 2))
    return dist, ids, torch.where(miss[..., None], 0.0, hit_vel)


def _crowded_scene(n=96, k=24, seed=0):
    """Cylinders and boxes of all sizes around the origins (some containing them, some below a layer, some
    unused), fans at any heading (also far outside +-pi); worlds 0-3 start outside, inside, on the face and on
    the corner of a 0.4 m box."""
    gen = torch.Generator().manual_seed(seed)
    r = lambda *s: torch.rand(*s, generator=gen)  # noqa: E731
    kind = (r(n, k) < 0.5).to(torch.int8)
    kind[r(n, k) < 0.1] = -1
    center, half, obst_yaw, height = r(n, k, 2) * 6 - 3, 0.02 + 0.8 * r(n, k, 2), r(n, k) * 7, 0.2 + 0.4 * r(n, k)
    pos = torch.cat([r(n, 2) * 2 - 1, 0.25 * torch.ones(n, 1)], dim=1)
    pos[:4, :2] = torch.tensor([[0.0, 0.0], [1.0, 0.1], [1.2, 0.0], [1.2, 0.2]])
    kind[:4, 0], center[:4, 0], half[:4, 0], obst_yaw[:4, 0], height[:4, 0] = 1, torch.tensor([1.0, 0.0]), 0.2, 0.0, 0.6
    return pos, (r(n) - 0.5) * 40.0, (kind, center, half, obst_yaw, height, r(n, k, 2))


def test_culled_pairs_give_what_every_pair_gives():
    for seed in range(3):
        pos, yaw, args = _crowded_scene(seed=seed)
        got = cast_fan_single_origin(pos, yaw, *args)
        dist, ids, vel = _dense_reference(pos, yaw, *args)
        assert torch.equal(got.distance_m, dist) and torch.equal(got.obstacle_id, ids)
        assert torch.equal(got.obstacle_vel_xy, vel)
        assert 0.2 < float((ids >= 0).float().mean()) < 0.95  # both hits and misses, in every layer
        # the warp kernel rounds differently in float32: up to ~5e-5 m on grazing hits, before the culling too
        ref = cast_fan(fan_origins_w(pos, yaw), yaw, *args, reference_w=pos)
        assert torch.allclose(got.distance_m.clamp(max=10.0), ref.distance_m.clamp(max=10.0), atol=1e-4, rtol=0.0)
        assert torch.equal(got.obstacle_id, ref.obstacle_id)


def test_no_obstacles_and_all_unused():
    pos, yaw = torch.tensor([[0.0, 0.0, 0.3]]), torch.zeros(1)
    empty = cast_fan_single_origin(pos, yaw, torch.zeros(1, 0, dtype=torch.int8), torch.zeros(1, 0, 2),
                                   torch.zeros(1, 0, 2), torch.zeros(1, 0), torch.zeros(1, 0), torch.zeros(1, 0, 2))
    unused = cast_fan_single_origin(pos, yaw, -torch.ones(1, 2, dtype=torch.int8), torch.ones(1, 2, 2),
                                    torch.ones(1, 2, 2), torch.zeros(1, 2), torch.ones(1, 2), torch.ones(1, 2, 2))
    for hits in (empty, unused):
        assert torch.all(hits.obstacle_id == -1) and torch.all(hits.distance_m == 1.0e6)
        assert torch.all(hits.obstacle_vel_xy == 0.0)
