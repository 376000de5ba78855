"""The BVH ray casters against MuJoCo's mj_multiRay on a 40 x 40 maze (fan and LiDAR, on every device here), world
isolation of the grouped mesh, the shared scene's per-world offsets, the split into BVH + primitives, clearance."""

import math

import mujoco
import numpy as np
import pytest
import torch

pytest.importorskip("warp")

from reasan.devices import warp_has_cpu  # noqa: E402
from reasan.raycast.bvh import StaticBvh, cast_fan_bvh, cast_lidar_bvh, clearance_bvh, nearer  # noqa: E402
from reasan.raycast.fan import MISS_DISTANCE_M, cast_fan, fan_angles_rad, fan_origins_w  # noqa: E402
from reasan.raycast.lidar import LIDAR_MISS_M, cast_lidar  # noqa: E402
from reasan.scene.layouts import CYLINDER, ObstacleLayout, maze_layout  # noqa: E402
from reasan.scene.triangles import MESH_SOURCE, TriangleSoup, box_triangles  # noqa: E402

TOL_M = 1e-4

WARP_CPU = warp_has_cpu()
"""False for a warp build without its CPU runtime (CUDA only): the tests on warp's CPU device skip there."""
DEVICES = (["cpu"] if WARP_CPU else []) + (["cuda"] if torch.cuda.is_available() else [])
needs_warp_cpu = pytest.mark.skipif(not WARP_CPU, reason="this warp install has no CPU runtime")


@pytest.fixture(scope="module")
def mazes():
    """Two different 40 x 40 mazes (~780 wall boxes each)."""
    layout, _, _, _ = maze_layout(2, seed=3)
    return layout


def world_geoms(layout: ObstacleLayout, w: int):
    on = (layout.kind[w] >= 0).numpy()
    return [getattr(layout, f)[w].numpy()[on] for f in ("kind", "center_xy_m", "half_extent_m", "yaw_rad", "height_m")]


def mj_rays(model, data, origin, vec, count):
    dist, geomid = np.zeros(count), np.zeros(count, np.int32)
    mujoco.mj_multiRay(model, data, np.asarray(origin, np.float64), vec.reshape(-1), None, 1, -1, geomid, dist, None,
                       count, mujoco.mjMAXVAL)
    return dist, geomid


@pytest.mark.parametrize("device", DEVICES)
def test_maze_fan_matches_mj_multiray(mazes, mujoco_scene, device):
    w = 1  # world 0's maze is in the same mesh: world 1's rays must not see it
    model, data = mujoco_scene(*world_geoms(mazes, w))
    bvh = StaticBvh.from_layout(mazes, device)
    assert bvh.num_groups == 2 and bool(bvh.slot_mask[w].sum() > 700)
    rng = np.random.default_rng(0)
    num_origins = 80
    origins = np.column_stack([rng.uniform(-30, 30, (num_origins, 2)), rng.uniform(0.02, 1.3, num_origins)])
    walls = np.flatnonzero(mazes.kind[w].numpy() >= 0)[:4]
    origins[:4, :2], origins[:4, 2] = mazes.center_xy_m[w, walls].numpy(), 0.3  # rays from inside a wall
    yaw = torch.tensor([0.0, 0.37])
    batch = torch.zeros(2, num_origins, 3)
    batch[w] = torch.as_tensor(origins, dtype=torch.float32)
    hits = cast_fan_bvh(batch.to(device), yaw.to(device), bvh)
    assert hits.distance_m.device.type == torch.device(device).type
    dist_w, ids_w = hits.distance_m[w].cpu().double().numpy(), hits.obstacle_id[w].cpu().numpy()
    headings = 0.37 + fan_angles_rad().double().numpy()
    vec = np.column_stack([np.cos(headings), np.sin(headings), np.zeros(180)])
    n_hit = n_miss = 0
    for o in range(num_origins):
        dist, geomid = mj_rays(model, data, origins[o], vec, 180)
        hit = geomid >= 0
        n_hit, n_miss = n_hit + int(hit.sum()), n_miss + int((~hit).sum())
        assert np.abs(dist_w[o, hit] - dist[hit]).max(initial=0.0) < TOL_M
        assert (dist_w[o, ~hit] == MISS_DISTANCE_M).all() and (ids_w[o, ~hit] == -1).all()
    assert n_hit > 5000 and n_miss > 500  # rays above the 1 m walls miss
    # the id names the slot whose box the ray hit: the hit point lies on that box's footprint boundary
    o, r = np.nonzero(ids_w >= 0)
    heading = headings[r]
    point = origins[o, :2] + dist_w[o, r, None] * np.column_stack([np.cos(heading), np.sin(heading)])
    c, half = mazes.center_xy_m[w].numpy()[ids_w[o, r]], mazes.half_extent_m[w].numpy()[ids_w[o, r]]
    q = np.abs(point - c) - half  # maze walls are unrotated boxes
    box_sd = np.hypot(*np.clip(q, 0.0, None).T) + np.minimum(q.max(axis=1), 0.0)
    assert np.abs(box_sd).max() < TOL_M
    assert (hits.obstacle_vel_xy == 0).all()


@pytest.mark.parametrize("device", DEVICES)
def test_maze_lidar_matches_mj_multiray(mazes, mujoco_scene, device):
    w = 0
    model, data = mujoco_scene(*world_geoms(mazes, w), floor=True)
    bvh = StaticBvh.from_layout(mazes, device)
    rng = np.random.default_rng(1)
    dirs = rng.normal(size=(6000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    tilt, heading = 0.12, 0.8
    quat = np.array([math.cos(heading / 2) * math.cos(tilt / 2), math.cos(heading / 2) * math.sin(tilt / 2),
                     math.sin(heading / 2) * math.sin(tilt / 2), math.sin(heading / 2) * math.cos(tilt / 2)])
    for origin in (np.array([0.6, -0.4, 0.45]), np.array([*mazes.center_xy_m[w, 0].numpy(), 0.5])):  # 2nd in a wall
        out = cast_lidar_bvh(torch.tensor(np.stack([origin, origin]), dtype=torch.float32, device=device),
                             torch.tensor(np.stack([quat, quat]), dtype=torch.float32, device=device),
                             torch.as_tensor(dirs, dtype=torch.float32, device=device)[None].expand(2, -1, -1), bvh)
        ours = out[w].cpu().double().numpy()
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, quat)
        dist, geomid = mj_rays(model, data, origin, dirs @ rot.reshape(3, 3).T, 6000)
        hit = geomid >= 0
        assert (ours[~hit] == LIDAR_MISS_M).all() and hit.sum() > 3000
        near = hit & (dist < 10.0)  # float32 kernels: grazing ground hits far away lose digits; the grid keeps < 10 m
        assert np.abs(ours[near] - dist[near]).max() < TOL_M


@needs_warp_cpu
def test_bvh_plus_primitives_equal_the_primitive_fan():
    """Static boxes in the BVH, a static cylinder and the moving slots as primitives: the nearer of the two is
    the primitive fan over every slot, ids and velocities included."""
    layout, _, _, _ = maze_layout(3, seed=5, rows=6, cols=6)
    extra = ObstacleLayout.empty(3, 3)
    extra.kind[:, 0], extra.center_xy_m[:, 0], extra.half_extent_m[:, 0], extra.height_m[:, 0] = CYLINDER, 0.9, 0.3, 1.0
    extra.kind[:, 1:] = torch.tensor([CYLINDER, 1], dtype=torch.int8)
    extra.center_xy_m[:, 1:] = torch.tensor([[-0.8, 0.2], [0.4, -1.1]])
    extra.half_extent_m[:, 1:] = 0.25
    extra.height_m[:, 1:] = 1.5
    extra.dynamic[:, 1:] = True
    lay = ObstacleLayout.cat_slots([layout, extra])
    vel = torch.randn(3, lay.max_obstacles, 2, generator=torch.Generator().manual_seed(0))
    vel[~lay.dynamic] = 0.0
    bvh = StaticBvh.from_layout(lay)
    base = torch.tensor([[0.1, 0.0, 0.3], [2.0, -1.0, 0.3], [-1.5, 1.2, 0.3]])
    yaw = torch.tensor([0.0, 1.0, -2.0])
    origins = fan_origins_w(base, yaw)
    ref = cast_fan(origins, yaw, lay.kind.int(), lay.center_xy_m, lay.half_extent_m, lay.yaw_rad, lay.height_m, vel,
                   reference_w=base)
    rest = torch.where(bvh.slot_mask, torch.full_like(lay.kind, -1), lay.kind).int()
    prim = cast_fan(origins, yaw, rest, lay.center_xy_m, lay.half_extent_m, lay.yaw_rad, lay.height_m, vel,
                    reference_w=base)
    got = nearer(prim, cast_fan_bvh(origins, yaw, bvh, reference_w=base))
    assert (got.distance_m - ref.distance_m).abs().max() < TOL_M
    primitive = ref.obstacle_id >= layout.max_obstacles  # the cylinder and the moving slots
    assert torch.equal(got.obstacle_id[primitive], ref.obstacle_id[primitive])
    wall = (ref.obstacle_id >= 0) & ~primitive  # overlapping walls tie at corners: either may be named
    assert ((got.obstacle_id[wall] >= 0) & (got.obstacle_id[wall] < layout.max_obstacles)).all()
    assert torch.equal(got.obstacle_vel_xy, ref.obstacle_vel_xy)
    assert bool((ref.obstacle_id >= layout.max_obstacles).any())  # the primitives are seen


@needs_warp_cpu
def test_shared_scene_offsets_and_clearance():
    """One mesh for three worlds at different offsets: each world sees the scene from its own spawn."""
    verts, faces = box_triangles(np.array([[3.0, 0.0]]), np.array([[0.5, 2.0]]), np.array([0.0]), np.array([1.0]))
    soup = TriangleSoup.of_mesh(verts, faces)
    offsets = torch.tensor([[0.0, 0.0], [1.0, 0.0], [0.0, 5.0]])
    bvh = StaticBvh.shared(soup, offsets)
    base = torch.tensor([[0.0, 0.0, 0.3]]).expand(3, -1)
    hits = cast_fan_bvh(base[:, None], torch.zeros(3), bvh)
    forward = hits.distance_m[:, 0, 90]  # ray 90 points along +x
    assert torch.allclose(forward[:2], torch.tensor([2.5, 1.5]), atol=1e-5) and forward[2] == MISS_DISTANCE_M
    assert (hits.obstacle_id[:2, 0, 90] == MESH_SOURCE).all()
    clear = clearance_bvh(base, bvh, max_m=10.0)
    assert torch.allclose(clear, torch.tensor([2.5, 1.5, math.hypot(2.5, 3.0)]), atol=1e-5)
    with pytest.raises(ValueError, match="one shared scene"):
        clearance_bvh(base[:2], StaticBvh.from_layout(maze_layout(2, seed=0, rows=3, cols=3)[0]))


@needs_warp_cpu
def test_lidar_bvh_equals_the_primitive_lidar_on_boxes():
    layout, _, _, _ = maze_layout(2, seed=8, rows=8, cols=8)
    bvh = StaticBvh.from_layout(layout)
    dirs = torch.nn.functional.normalize(torch.randn(2, 2000, 3, generator=torch.Generator().manual_seed(2)), dim=-1)
    base = torch.tensor([[0.3, 0.2, 0.4], [-1.0, 0.5, 0.4]])
    quat = torch.tensor([[1.0, 0.0, 0.0, 0.0], [math.cos(0.4), 0.0, 0.0, math.sin(0.4)]])
    ref = cast_lidar(base, quat, (0.0, 0.0, 0.0), dirs, layout.kind.int(), layout.center_xy_m, layout.half_extent_m,
                     layout.yaw_rad, layout.height_m)
    got = cast_lidar_bvh(base, quat, dirs, bvh)
    near = ref < 10.0
    assert (got[near] - ref[near]).abs().max() < TOL_M and bool((~near).any())
    capped = cast_lidar_bvh(base, quat, dirs, bvh, cap_m=2.0)
    assert torch.equal(capped[ref < 1.99], got[ref < 1.99]) and (capped[ref > 2.01] == LIDAR_MISS_M).all()


@needs_warp_cpu
def test_bench_maze_prints_a_row(capsys):
    from reasan.cli import bench

    bench.main(["raycast", "--scene", "maze", "--num-worlds", "1", "--device", "cpu"])
    lines = [line.split() for line in capsys.readouterr().out.splitlines()]
    row = next(cells for cells in lines if cells and cells[0] == "1")
    # the BVH build of one world can round to 0.00 s; every per-call time must be positive
    assert len(row) == 9 and 700 < float(row[1]) < 900 and float(row[2]) >= 0 and all(float(c) > 0 for c in row[3:])
