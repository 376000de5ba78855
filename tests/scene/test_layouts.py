"""Obstacle layouts: representation, occupied() geometry, and the training/evaluation scene generators."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from reasan.scene.eval_scenes import dymaze, hold, scadense, scasparse
from reasan.scene import generators as scene_generators
from reasan.scene.layouts import (
    DYNAMIC_HEIGHT_M,
    DYNAMIC_SHAPES,
    ObstacleLayout,
    maze_layout,
    maze_origin_xy,
    scatter,
    softchase_static,
)
from reasan.scene.maze import maze_cell_distances

GENERATORS = {
    "softchase": lambda seed: softchase_static(6, seed),
    "scatter": lambda seed: scatter(6, seed),
    "maze": lambda seed: maze_layout(2, seed, rows=16, cols=16),
    "scasparse": lambda seed: scasparse(3, seed),
    "scadense": lambda seed: scadense(2, seed, area_m=14.0),
    "dymaze": lambda seed: dymaze(3, seed, rows=12, cols=12),
    "hold": lambda seed: hold(6, seed),
}


def _layout(out) -> ObstacleLayout:
    return out[0] if isinstance(out, tuple) else out


def _assert_layout_equal(a: ObstacleLayout, b: ObstacleLayout):
    for name in ("kind", "center_xy_m", "half_extent_m", "yaw_rad", "height_m", "dynamic"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name


@pytest.mark.parametrize("name", list(GENERATORS))
def test_deterministic_per_seed_and_different_across_seeds(name):
    a, b, c = (GENERATORS[name](s) for s in (3, 3, 4))
    _assert_layout_equal(_layout(a), _layout(b))
    if isinstance(a, tuple):
        for x, y in zip(a[1:3], b[1:3]):
            assert torch.equal(x, y)
    la, lc = _layout(a), _layout(c)
    assert la.max_obstacles != lc.max_obstacles or not torch.equal(la.center_xy_m, lc.center_xy_m)


@pytest.mark.parametrize("name", list(GENERATORS))
def test_shapes_dtypes_and_padding(name):
    lay = _layout(GENERATORS[name](1))
    n, k = lay.num_worlds, lay.max_obstacles
    assert lay.kind.dtype == torch.int8 and lay.dynamic.dtype == torch.bool
    assert lay.center_xy_m.shape == (n, k, 2) and lay.center_xy_m.dtype == torch.float32
    assert set(lay.kind.unique().tolist()) <= {-1, 0, 1}
    pad = lay.kind == -1
    assert (lay.half_extent_m[pad] == 0).all() and (lay.height_m[pad] == 0).all() and (lay.center_xy_m[pad] == 0).all()
    act = lay.active
    assert (lay.half_extent_m[act] > 0).all() and (lay.height_m[act] > 0).all()
    cyl = lay.kind == 0
    assert (lay.half_extent_m[cyl][:, 0] == lay.half_extent_m[cyl][:, 1]).all() and (lay.yaw_rad[cyl] == 0).all()
    # Static slots first, active ones compacted to the front; dynamic slots are the same trailing block everywhere.
    dyn_cols = lay.dynamic.any(dim=0)
    assert (lay.dynamic == dyn_cols[None]).all()
    n_static = int((~dyn_cols).sum())
    assert not dyn_cols[:n_static].any()
    static_act = act[:, :n_static].int()
    assert (static_act[:, 1:] <= static_act[:, :-1]).all()
    assert lay.to("cpu").max_obstacles == k and lay.select([0]).num_worlds == 1


def test_occupied_hand_cases_rotated_box_and_cylinder():
    # World 0: box half (1.0, 0.2) yawed 45 deg at (1, 1); cylinder r 0.5 at (-2, 0). World 1: nothing active.
    lay = ObstacleLayout.from_numpy(
        kind=[[1, 0], [-1, -1]], center_xy_m=[[[1.0, 1.0], [-2.0, 0.0]], [[0, 0], [0, 0]]],
        half_extent_m=[[[1.0, 0.2], [0.5, 0.5]], [[0, 0], [0, 0]]], yaw_rad=[[math.pi / 4, 0.0], [0.0, 0.0]],
        height_m=[[1.0, 2.0], [0.0, 0.0]], dynamic=[[False, True], [False, False]])
    s = math.sqrt(0.5)
    pts = torch.tensor([
        [1.0 + 0.9 * s, 1.0 + 0.9 * s],    # along the box's long axis, inside (0.9 < 1.0)
        [1.0 + 1.1 * s, 1.0 + 1.1 * s],    # past its end
        [1.0 + 0.3 * s, 1.0 - 0.3 * s],    # across it, 0.3 > 0.2: outside (axis-aligned box would contain it)
        [1.0 + 0.15 * s, 1.0 - 0.15 * s],  # across, inside
        [-2.0, 0.45], [-2.0, 0.55], [-1.6, 0.35],
    ])
    expect = torch.tensor([True, False, False, True, True, False, False])
    occ = lay.occupied(pts[None].expand(2, -1, -1))
    assert torch.equal(occ[0], expect) and not occ[1].any()
    # Inflation: 0.1 m past the box end / 0.05 m past the cylinder become occupied; dynamic can be excluded.
    infl = lay.occupied(pts[None].expand(2, -1, -1), inflate_m=0.11)[0]
    assert infl[1] and infl[2] and infl[5]
    assert not lay.occupied(torch.tensor([[[-2.0, 0.0]]]).expand(2, 1, 2), include_dynamic=False).any()
    # Inflated box corners are rounded: a point 0.1 m beyond the corner diagonally is outside at inflate 0.12.
    corner_local = np.array([1.0 + 0.1 * s, 0.2 + 0.1 * s])
    rot = np.array([[s, -s], [s, s]])
    corner = torch.tensor(np.array([[rot @ corner_local + 1.0]]), dtype=torch.float32).expand(2, 1, 2)
    assert not lay.occupied(corner, inflate_m=0.09)[0, 0] and lay.occupied(corner, inflate_m=0.11)[0, 0]
    sd = lay.signed_distance(pts[None].expand(2, -1, -1))
    assert sd[0, 4].item() == pytest.approx(-0.05, abs=1e-5) and math.isinf(sd[1, 0].item())


def test_footprint_gaps_nearest_and_take_per_world():
    # World 0: box half (1.0, 0.2) yawed 90 deg at (3, 0), cylinder r 0.5 at (0, 2), unused slot; world 1: a
    # cylinder r 1 at (-4, 0) and two unused slots.
    lay = ObstacleLayout.from_numpy(
        kind=[[1, 0, -1], [0, -1, -1]], center_xy_m=[[[3.0, 0.0], [0.0, 2.0], [0, 0]], [[-4.0, 0.0], [0, 0], [0, 0]]],
        half_extent_m=[[[1.0, 0.2], [0.5, 0.5], [0, 0]], [[1.0, 1.0], [0, 0], [0, 0]]],
        yaw_rad=[[math.pi / 2, 0.0, 0.0], [0.0, 0.0, 0.0]], height_m=[[1.0, 1.0, 0.0], [1.0, 0.0, 0.0]],
        dynamic=[[False, True, False], [False, False, False]])
    xy = torch.tensor([[0.0, 0.0], [-4.5, 0.0]])
    gaps = lay.footprint_gaps(xy)
    # the yawed box's near face is at x = 3 - 0.2; the second point is inside world 1's cylinder
    assert gaps[0, :2].tolist() == pytest.approx([2.8, 1.5], abs=1e-5) and math.isinf(gaps[0, 2].item())
    assert gaps[1, 0].item() == pytest.approx(-0.5, abs=1e-5) and math.isinf(gaps[1, 1].item())
    # bounding circles: the box's is sqrt(1.04) around (3, 0), so the cylinder (gap 1.5) is nearer in world 0
    near = lay.nearest(xy, 2)
    assert near[0].tolist() == [1, 0] and near[1, 0].item() == 0
    picked = lay.take(near)
    assert picked.max_obstacles == 2 and picked.kind[0].tolist() == [0, 1] and bool(picked.dynamic[0, 0])
    assert torch.equal(picked.center_xy_m[1, 0], torch.tensor([-4.0, 0.0]))
    assert lay.nearest(xy, 10).shape == (2, 3)


def test_softchase_spawn_clear_and_structure():
    lay = softchase_static(32, 0)
    origin = torch.zeros(32, 1, 2)
    assert not lay.occupied(origin, inflate_m=0.3).any()
    assert not lay.occupied(origin, inflate_m=0.9 - 1e-4).any()
    assert not lay.dynamic.any() and (lay.kind[lay.active] == 1).all()
    assert lay.max_obstacles <= 100
    count = lay.active.sum(dim=1)
    assert (count >= 3 * 20).all()  # at most a handful of the 25 composites fall in the spawn area
    c = lay.center_xy_m[lay.active]
    assert c.abs().max() <= 3.6 + 0.75 + 0.7  # grid corner + jitter + composite half size (may poke past 4.5 m)
    edge = 2 * lay.half_extent_m[lay.active]
    assert edge.min() >= 0.08 - 1e-6 and edge.max() <= 0.36 + 1e-6
    h = lay.height_m[lay.active]
    assert h.min() >= 0.5 and h.max() <= 1.5


def test_scatter_dynamic_slots_and_pillars():
    lay = scatter(16, 2)
    dyn = lay.dynamic
    assert dyn.sum(dim=1).eq(9).all() and dyn[:, -9:].all()
    on = dyn & lay.active
    shapes = {(int(k), round(float(h), 3)) for k, h in zip(lay.kind[on], lay.half_extent_m[on][:, 0])}
    assert shapes <= {(k, round(h, 3)) for k, h in DYNAMIC_SHAPES}
    assert (lay.height_m[dyn & lay.active] == DYNAMIC_HEIGHT_M).all()
    assert (lay.kind[dyn & ~lay.active] == -1).all()
    static = lay.active & ~dyn
    edge = 2 * lay.half_extent_m[static]
    assert edge.min() >= 0.2 - 1e-6 and edge.max() <= 0.3 + 1e-6 and (lay.yaw_rad[static] == 0).all()
    assert not lay.occupied(torch.zeros(16, 1, 2), inflate_m=0.3).any()
    _dynamic_start_clear_of_static(lay)


def _dynamic_start_clear_of_static(lay: ObstacleLayout):
    dyn = lay.dynamic & lay.active
    sd = lay.signed_distance(lay.center_xy_m, include_dynamic=False)
    half = lay.half_extent_m
    radius = torch.where(lay.kind == 1, half.norm(dim=-1), half[..., 0])
    assert (sd[dyn] > radius[dyn]).all()


def test_maze_layout_spawn_goal_and_walls():
    rows = cols = 16
    lay, spawn, goal, walls = maze_layout(3, 5, rows=rows, cols=cols)
    assert len(walls) == 3 and spawn.shape == (3, 2) and not lay.dynamic.any()
    ox, oy = maze_origin_xy(rows, cols)
    for i, (h, v) in enumerate(walls):
        s = (int((spawn[i, 1] - oy) // 1.75), int((spawn[i, 0] - ox) // 1.75))
        g = (int((goal[i, 1] - oy) // 1.75), int((goal[i, 0] - ox) // 1.75))
        assert 3 <= maze_cell_distances((h, v), s)[g] <= 12
    assert not lay.occupied(spawn[:, None], inflate_m=0.5).any()
    assert not lay.occupied(goal[:, None], inflate_m=0.5).any()


def test_dymaze_and_hold_dynamic_slots_flagged():
    lay, spawn, goal, walls = dymaze(4, 1, rows=12, cols=12, num_dynamic=4)
    assert lay.dynamic[:, -4:].all() and not lay.dynamic[:, :-4].any()
    assert (lay.active & lay.dynamic).sum(dim=1).eq(4).all()
    _dynamic_start_clear_of_static(lay)
    ox, oy = maze_origin_xy(12, 12)
    for i, walls_i in enumerate(walls):
        s = (int((spawn[i, 1] - oy) // 1.75), int((spawn[i, 0] - ox) // 1.75))
        d = maze_cell_distances(walls_i, s)
        for x, y in lay.center_xy_m[i, -4:].tolist():
            assert 2 <= d[int((y - oy) // 1.75), int((x - ox) // 1.75)] <= 14  # in the corridors near the spawn
    lay, spawn, goal = hold(32, 0)
    assert lay.max_obstacles == 4 and lay.dynamic.all()
    count = lay.active.sum(dim=1)
    assert count.min() >= 2 and count.max() <= 4 and len(set(count.tolist())) > 1
    r = lay.center_xy_m[lay.active].norm(dim=-1)
    assert r.min() >= 2.0 and r.max() <= 4.0
    assert torch.equal(spawn, goal) and (spawn == 0).all()


def _min_static_spacing(lay: ObstacleLayout) -> float:
    out = math.inf
    for w in range(lay.num_worlds):
        sel = lay.active[w] & ~lay.dynamic[w]
        c = lay.center_xy_m[w][sel]
        d = torch.cdist(c, c) + torch.eye(c.shape[0]) * 1e9
        out = min(out, d.min().item())
    return out


def test_sca_spacing_start_goal_and_clearance():
    sparse, s_sp, g_sp = scasparse(3, 0)
    dense, s_de, g_de = scadense(3, 0)
    sp, de = _min_static_spacing(sparse), _min_static_spacing(dense)
    assert sp >= 2.5 - 1e-4 and de >= 1.4 - 1e-4 and sp > de and de < 2.5
    assert (dense.active & ~dense.dynamic).sum() > 2 * (sparse.active & ~sparse.dynamic).sum()
    for lay, s, g in ((sparse, s_sp, g_sp), (dense, s_de, g_de)):
        d = (g - s).norm(dim=-1)
        assert (d >= 10.0).all() and (d <= 15.0).all()
        ends = torch.stack([s, g], dim=1)
        assert not lay.occupied(ends, inflate_m=0.8 - 1e-4).any()
        assert (lay.dynamic & lay.active).sum(dim=1).eq(3).all() and lay.dynamic[:, -3:].all()
        _dynamic_start_clear_of_static(lay)


def test_every_scene_file_names_a_known_generator_or_is_a_mesh_scene():
    import tomllib
    from pathlib import Path

    from reasan.scene.mesh_scene import read_scene_file

    files = sorted((Path(__file__).resolve().parents[2] / "reasan/cfg/scenes").glob("*.toml"))
    assert files
    for f in files:
        name = tomllib.loads(f.read_text())["generator"]
        if name == "mesh":
            assert read_scene_file(f).cfg is not None
        else:
            assert scene_generators.generator(name) in scene_generators.GENERATORS.values()
    with pytest.raises(ValueError, match="unknown scene generator 'nope'; valid: softchase_static"):
        scene_generators.generator("nope")
