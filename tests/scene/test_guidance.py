"""Guidance fields: stepping along the direction reaches the goal in exactly the BFS distance, zero where it must."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from reasan.scene.guidance import BatchedGuidance, GuidanceField, occupancy_grid
from reasan.scene.layouts import ObstacleLayout
from reasan.scene.maze import perfect_maze

_STEP = {(1, 0): (0, 1), (-1, 0): (0, -1), (0, 1): (1, 0), (0, -1): (-1, 0)}  # (dx, dy) -> (d_row, d_col)


def _crosses_wall(walls, r, c, dr, dc) -> bool:
    if walls is None:
        return False
    h, v = walls
    if dr == 1:
        return bool(h[r + 1, c])
    if dr == -1:
        return bool(h[r, c])
    if dc == 1:
        return bool(v[r, c + 1])
    return bool(v[r, c])


def _check_descent(field: GuidanceField, walls=None):
    """From every reachable cell, following the direction reaches the goal in exactly `distance` steps."""
    occ, dist, direction = field.occupancy, field.distance, field.direction.numpy()
    rows, cols = occ.shape
    for r0 in range(rows):
        for c0 in range(cols):
            d = int(dist[r0, c0])
            if d < 0:
                np.testing.assert_array_equal(direction[r0, c0], [0.0, 0.0])
                continue
            r, c = r0, c0
            for _ in range(d):
                dx, dy = direction[r, c]
                assert (abs(dx) + abs(dy)) == 1.0 and dx * dy == 0.0
                dr, dc = _STEP[(int(dx), int(dy))]
                assert not _crosses_wall(walls, r, c, dr, dc)
                r, c = r + dr, c + dc
                assert 0 <= r < rows and 0 <= c < cols and not occ[r, c]
            assert (r, c) == field.goal_cell
            np.testing.assert_array_equal(direction[r, c], [0.0, 0.0])


@pytest.mark.parametrize("seed", range(4))
def test_random_occupancy_descent_and_unreachable_zero(seed):
    rng = np.random.default_rng(seed)
    occ = rng.random((17, 23)) < 0.3
    goal = (8, 11)
    occ[7:10, 10:13] = False  # keep the goal's neighbourhood open so the reachable set is not trivial
    field = GuidanceField(occ, 0.5, (-2.0, 1.0), goal)
    assert (field.distance[occ] == -1).all()
    assert (field.distance >= 0).sum() > 9
    _check_descent(field)
    # Unreachable free cells exist for some seeds: their direction is zero (checked in _check_descent).


def test_walled_off_region_is_unreachable():
    occ = np.zeros((6, 6), bool)
    occ[:, 3] = True  # a wall column splits the grid
    field = GuidanceField(occ, 1.0, (0.0, 0.0), (2, 1))
    assert (field.distance[:, 4:] == -1).all() and (field.distance[:, :3] >= 0).all()
    assert (field.direction[:, 3:] == 0).all()
    _check_descent(field)


@pytest.mark.parametrize("seed", range(3))
def test_maze_guidance_never_crosses_walls(seed):
    walls = perfect_maze(14, 10, seed)
    field = GuidanceField.for_maze(walls, (5, 7), cell_m=1.75, origin_xy_m=(-8.75, -12.25))
    assert (field.distance >= 0).all()  # perfect maze: every cell reaches the goal
    _check_descent(field, walls)


def test_lookup_cell_centres_outside_and_nan():
    occ = np.zeros((4, 5), bool)
    field = GuidanceField(occ, 0.5, (1.0, -1.0), (0, 0))
    rows, cols = np.meshgrid(np.arange(4), np.arange(5), indexing="ij")
    centres = torch.tensor(np.stack([1.0 + (cols.ravel() + 0.5) * 0.5, -1.0 + (rows.ravel() + 0.5) * 0.5], -1),
                           dtype=torch.float32)
    torch.testing.assert_close(field.lookup(centres), field.direction.reshape(-1, 2))
    outside = torch.tensor([[0.99, 0.0], [3.51, 0.0], [2.0, -1.01], [2.0, 1.0], [float("nan"), 0.0], [50.0, 50.0]])
    assert (field.lookup(outside) == 0).all()
    # Cell (0, 1) points -x, toward the goal.
    torch.testing.assert_close(field.lookup(torch.tensor([[1.7, -0.9]])), torch.tensor([[-1.0, 0.0]]))


def test_goal_in_occupied_cell_raises():
    occ = np.zeros((3, 3), bool)
    occ[1, 1] = True
    with pytest.raises(ValueError):
        GuidanceField(occ, 1.0, (0, 0), (1, 1))


def test_batched_lookup_equals_per_world_lookup():
    rng = np.random.default_rng(5)
    fields, walls_list = [], []
    for w in range(5):
        occ = rng.random((9, 12)) < 0.25
        goal = (int(rng.integers(9)), int(rng.integers(12)))
        occ[goal] = False
        walls = perfect_maze(9, 12, w) if w % 2 else None
        walls_list.append(walls if walls is not None else (np.zeros((10, 12), bool), np.zeros((9, 13), bool)))
        fields.append(GuidanceField(occ, 0.4, (float(w), -float(w)), goal, walls))
    batched = BatchedGuidance.from_fields(fields)
    ids = torch.as_tensor(rng.integers(0, 5, size=400))
    pts = torch.as_tensor(rng.uniform(-2.0, 10.0, size=(400, 2)), dtype=torch.float32)
    expect = torch.stack([fields[int(i)].lookup(p[None])[0] for i, p in zip(ids, pts)])
    torch.testing.assert_close(batched.lookup(ids, pts), expect)
    assert (expect != 0).any() and (expect == 0).all(dim=1).any()
    # build() from the same inputs gives the same grids.
    built = BatchedGuidance.build(np.stack([f.occupancy for f in fields]), np.array([f.goal_cell for f in fields]),
                                  0.4, np.array([f.origin_xy_m for f in fields]), walls_list)
    torch.testing.assert_close(built.direction, batched.direction)
    torch.testing.assert_close(built.lookup(ids, pts), expect)
    d = batched.lookup_distance(ids, pts)
    inside = torch.stack([fields[int(i)].cell_index(p[None])[2][0] for i, p in zip(ids, pts)])
    assert (d[~inside] == -1).all()


def test_occupancy_grid_from_layout_routes_around_a_box():
    layout = ObstacleLayout.from_numpy([[1]], [[[0.0, 0.0]]], [[[0.3, 2.0]]], [[0.0]], [[1.0]], [[False]])
    occ = occupancy_grid(layout, 0.25, (-3.0, -3.0), (24, 24), inflate_m=0.2)[0]
    assert occ.shape == (24, 24) and occ[12, 12] and not occ[0, 0]
    field = GuidanceField(occ, 0.25, (-3.0, -3.0), (12, 20))  # goal at x = +2.125 m, behind the box
    start = torch.tensor([[-2.0, 0.1]])
    assert field.distance[12, 4] > 16  # the straight line is blocked; the path goes around
    _check_descent(field)
    assert (field.lookup(start) != 0).any()
