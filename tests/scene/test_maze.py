"""Perfect mazes: spanning-tree structure, closed borders, BFS path lengths, merged wall boxes, spawn/goal bounds."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest
import torch

from reasan.scene.layouts import ObstacleLayout
from reasan.scene.maze import (
    cell_center_xy,
    maze_cell_distances,
    maze_obstacles,
    perfect_maze,
    perfect_mazes,
    sample_spawn_goal,
    sample_spawn_goals,
)


def _open_passages(h: np.ndarray, v: np.ndarray) -> int:
    return int((~h[1:-1, :]).sum() + (~v[:, 1:-1]).sum())


def _reference_bfs(h: np.ndarray, v: np.ndarray, start) -> np.ndarray:
    """Plain-Python BFS over the maze cells (independent of the numpy implementation)."""
    rows, cols = v.shape[0], h.shape[1]
    dist = -np.ones((rows, cols), dtype=int)
    dist[start] = 0
    queue = deque([tuple(start)])
    while queue:
        r, c = queue.popleft()
        moves = [((r + 1, c), h[r + 1, c]), ((r - 1, c), h[r, c]), ((r, c + 1), v[r, c + 1]), ((r, c - 1), v[r, c])]
        for (nr, nc), wall in moves:
            if not wall and 0 <= nr < rows and 0 <= nc < cols and dist[nr, nc] < 0:
                dist[nr, nc] = dist[r, c] + 1
                queue.append((nr, nc))
    return dist


@pytest.mark.parametrize("rows,cols,seed", [(40, 40, 0), (7, 13, 1), (1, 6, 2), (5, 1, 3), (1, 1, 4), (12, 9, 5)])
def test_perfect_maze_is_a_spanning_tree_with_closed_borders(rows, cols, seed):
    h, v = perfect_maze(rows, cols, np.random.default_rng(seed))
    assert h.shape == (rows + 1, cols) and v.shape == (rows, cols + 1)
    assert h.dtype == bool and v.dtype == bool
    assert h[0].all() and h[-1].all() and v[:, 0].all() and v[:, -1].all()
    assert _open_passages(h, v) == rows * cols - 1
    d = maze_cell_distances((h, v), (0, 0))
    assert (d >= 0).all()  # connected + (cells - 1) edges => exactly one path between any two cells
    np.testing.assert_array_equal(d, _reference_bfs(h, v, (0, 0)))


def test_batched_mazes_are_each_perfect_and_distinct():
    h, v = perfect_mazes(6, 15, 15, 7)
    for i in range(6):
        assert _open_passages(h[i], v[i]) == 15 * 15 - 1
        assert (maze_cell_distances((h[i], v[i]), (3, 4)) >= 0).all()
    assert len({h[i].tobytes() + v[i].tobytes() for i in range(6)}) == 6


def test_maze_is_deterministic_per_seed():
    a, b, c = perfect_maze(10, 10, 3), perfect_maze(10, 10, np.random.default_rng(3)), perfect_maze(10, 10, 4)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not (np.array_equal(a[0], c[0]) and np.array_equal(a[1], c[1]))


def test_cell_distances_hand_case_and_cap():
    # 2 x 2 maze: passages (0,0)-(0,1), (0,1)-(1,1), (1,1)-(1,0); wall between (0,0) and (1,0).
    h = np.ones((3, 2), bool)
    v = np.ones((2, 3), bool)
    v[0, 1] = False  # (0,0) <-> (0,1)
    h[1, 1] = False  # (0,1) <-> (1,1)
    v[1, 1] = False  # (1,0) <-> (1,1)
    d = maze_cell_distances((h, v), (0, 0))
    np.testing.assert_array_equal(d, [[0, 1], [3, 2]])
    capped = maze_cell_distances((h, v), (0, 0), max_distance=2)
    np.testing.assert_array_equal(capped, [[0, 1], [-1, 2]])


@pytest.mark.parametrize("lo,hi", [(3, 12), (1, 1), (5, 8)])
def test_spawn_goal_path_length_within_bounds_for_many_seeds(lo, hi):
    for seed in range(40):
        walls = perfect_maze(12, 12, seed)
        spawn, goal = sample_spawn_goal(walls, np.random.default_rng(1000 + seed), lo, hi)
        assert lo <= maze_cell_distances(walls, spawn)[goal] <= hi


def test_batched_spawn_goal_on_default_maze():
    h, v = perfect_mazes(8, 40, 40, 11)
    s, g = sample_spawn_goals(h, v, 12)
    for i in range(8):
        assert 3 <= maze_cell_distances((h[i], v[i]), s[i])[tuple(g[i])] <= 12
    np.testing.assert_array_equal(s, sample_spawn_goals(h, v, 12)[0])


def test_impossible_bounds_raise():
    walls = perfect_maze(2, 2, 0)
    with pytest.raises(ValueError):
        sample_spawn_goal(walls, 0, 10, 12)


def test_wall_boxes_cover_walls_and_leave_passages_open():
    rows, cols, cell, t = 9, 11, 1.75, 0.15
    h, v = perfect_maze(rows, cols, 21)
    origin = (-3.0, 2.0)
    boxes = maze_obstacles((h, v), cell_m=cell, wall_thickness_m=t, wall_height_m=1.0, origin_xy_m=origin)
    assert len(boxes) < h.sum() + v.sum()  # collinear segments merged
    assert all(b.yaw_rad == 0.0 and b.height_m == 1.0 and min(b.half_extent_m) == pytest.approx(t / 2) for b in boxes)
    k = len(boxes)
    layout = ObstacleLayout.from_numpy(
        np.ones((1, k)), [[b.center_xy_m for b in boxes]], [[b.half_extent_m for b in boxes]],
        np.zeros((1, k)), np.ones((1, k)), np.zeros((1, k), bool))
    ox, oy = origin
    r, c = np.nonzero(np.ones_like(h))
    h_mid = np.stack([ox + (c + 0.5) * cell, oy + r * cell], -1)
    r2, c2 = np.nonzero(np.ones_like(v))
    v_mid = np.stack([ox + c2 * cell, oy + (r2 + 0.5) * cell], -1)
    mids = torch.tensor(np.concatenate([h_mid, v_mid])[None], dtype=torch.float32)
    wall = np.concatenate([h.ravel(), v.ravel()])
    occ = layout.occupied(mids)[0].numpy()
    np.testing.assert_array_equal(occ, wall)
    # Cell centres are free by (cell/2 - t/2).
    rr, cc = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    centres = torch.tensor(cell_center_xy(np.stack([rr, cc], -1).reshape(-1, 2), cell, origin)[None],
                           dtype=torch.float32)
    assert not layout.occupied(centres, inflate_m=cell / 2 - t / 2 - 1e-3).any()
