"""Perfect mazes on a cell grid: generation (randomized depth-first search), path lengths, wall boxes, spawn/goal.

Cell (row, col): row counts along world +y, col along +x; with origin (ox, oy) at the maze's lower-left
corner, cell (r, c) spans x in [ox + c*cell_m, ox + (c+1)*cell_m], y in [oy + r*cell_m, oy + (r+1)*cell_m].

Walls are two bool arrays (True = wall present):
  h_walls (rows+1, cols): h_walls[r, c] is the horizontal edge at y = oy + r*cell_m below cell (r, c)
      (row 0 and row `rows` are the south and north borders);
  v_walls (rows, cols+1): v_walls[r, c] is the vertical edge at x = ox + c*cell_m left of cell (r, c)
      (columns 0 and `cols` are the west and east borders).
A perfect maze keeps all borders closed and opens exactly rows*cols - 1 interior edges forming a spanning tree
of the cells, so exactly one path joins any two cells.

The release trains navigation in 40 x 40 mazes of 1.75 m cells and constrains goals by maze path length; the
defaults here (3 to 12 cells) are this package's choice.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

from reasan.scene.guidance import grid_distances

DEFAULT_ROWS = 40
DEFAULT_COLS = 40
DEFAULT_CELL_M = 1.75
DEFAULT_WALL_THICKNESS_M = 0.15
DEFAULT_WALL_HEIGHT_M = 1.0
DEFAULT_MIN_PATH_CELLS = 3
DEFAULT_MAX_PATH_CELLS = 12

Walls = tuple[np.ndarray, np.ndarray]

# DFS moves: (d_row, d_col) = north (+y), south, east (+x), west.
_DR = np.array([1, -1, 0, 0])
_DC = np.array([0, 0, 1, -1])


class Box(NamedTuple):
    """One vertical box: centre (x, y) m, half sizes along its own x/y m, yaw rad, full height m (bottom z=0)."""

    center_xy_m: tuple[float, float]
    half_extent_m: tuple[float, float]
    yaw_rad: float
    height_m: float


def as_rng(rng: np.random.Generator | int | None) -> np.random.Generator:
    """A numpy Generator from a Generator (returned as is), an int seed, or None (seed 0)."""
    if isinstance(rng, np.random.Generator):
        return rng
    return np.random.default_rng(0 if rng is None else int(rng))


def perfect_mazes(num_mazes: int, rows: int, cols: int, rng: np.random.Generator | int | None) -> Walls:
    """`num_mazes` independent perfect mazes by a lock-step randomized DFS (recursive backtracker).

    Every maze takes exactly 2*rows*cols - 1 steps (rows*cols - 1 carves, rows*cols pops), so the batch
    advances together with numpy ops. Returns h_walls (num_mazes, rows+1, cols) and v_walls
    (num_mazes, rows, cols+1) bool.
    """
    if rows < 1 or cols < 1:
        raise ValueError(f"maze needs at least one cell, got {rows} x {cols}")
    rng = as_rng(rng)
    n, cells = int(num_mazes), rows * cols
    h = np.ones((n, rows + 1, cols), dtype=bool)
    v = np.ones((n, rows, cols + 1), dtype=bool)
    visited = np.zeros((n, cells), dtype=bool)
    stack = np.zeros((n, cells), dtype=np.int64)
    sp = np.ones(n, dtype=np.int64)
    ar = np.arange(n)
    start = rng.integers(0, cells, size=n)
    stack[:, 0] = start
    visited[ar, start] = True
    for _ in range(2 * cells - 1):
        cur = stack[ar, sp - 1]
        r, c = np.divmod(cur, cols)
        nr, nc = r[:, None] + _DR, c[:, None] + _DC
        inb = (nr >= 0) & (nr < rows) & (nc >= 0) & (nc < cols)
        nidx = np.clip(nr, 0, rows - 1) * cols + np.clip(nc, 0, cols - 1)
        ok = inb & ~visited[ar[:, None], nidx]
        keys = np.where(ok, rng.random((n, 4)), -1.0)
        move = keys.argmax(axis=1)
        carve = ok[ar, move]
        w = np.nonzero(carve)[0]
        mw, rw, cw = move[w], r[w], c[w]
        for m, (hr, vc) in enumerate(((1, None), (0, None), (None, 1), (None, 0))):
            sel = mw == m
            if hr is not None:
                h[w[sel], rw[sel] + hr, cw[sel]] = False
            else:
                v[w[sel], rw[sel], cw[sel] + vc] = False
        nb = nidx[w, mw]
        visited[w, nb] = True
        stack[w, sp[w]] = nb
        sp[w] += 1
        sp[~carve] -= 1
    assert (sp == 0).all() and visited.all()
    return h, v


def perfect_maze(rows: int, cols: int, rng: np.random.Generator | int | None) -> Walls:
    """One perfect maze of rows x cols cells: (h_walls (rows+1, cols), v_walls (rows, cols+1)) bool."""
    h, v = perfect_mazes(1, rows, cols, rng)
    return h[0], v[0]


def _maze_shape(walls: Walls) -> tuple[int, int]:
    h, v = np.asarray(walls[0]), np.asarray(walls[1])
    rows, cols = h.shape[-2] - 1, h.shape[-1]
    if v.shape[-2:] != (rows, cols + 1):
        raise ValueError(f"wall arrays do not match: h {h.shape}, v {v.shape}")
    return rows, cols


def maze_cell_distances(walls: Walls, start_cell: Sequence[int], max_distance: int | None = None) -> np.ndarray:
    """Maze path length in cells (rows, cols) int32 from start_cell (row, col) to every cell (BFS).

    -1 marks cells not reached (none in a perfect maze unless max_distance cuts the search).
    """
    rows, cols = _maze_shape(walls)
    free = np.ones((1, rows, cols), dtype=bool)
    d = grid_distances(free, np.array([start_cell]), np.asarray(walls[0], bool), np.asarray(walls[1], bool),
                       max_steps=max_distance)
    return d[0]


def _wall_runs(walls: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Maximal runs of True along the last axis of (B, L, S) bool: (batch, line, first, last) index arrays."""
    pad = np.zeros(walls.shape[:-1] + (1,), dtype=bool)
    padded = np.concatenate([pad, walls, pad], axis=-1)
    starts = padded[..., 1:-1] & ~padded[..., :-2]
    ends = padded[..., 1:-1] & ~padded[..., 2:]
    b, line, first = np.nonzero(starts)
    _, _, last = np.nonzero(ends)
    return b, line, first, last


def maze_wall_boxes(
    h_walls: np.ndarray,
    v_walls: np.ndarray,
    cell_m: float = DEFAULT_CELL_M,
    wall_thickness_m: float = DEFAULT_WALL_THICKNESS_M,
    origin_xy_m: np.ndarray | Sequence[float] = (0.0, 0.0),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batched wall boxes (collinear consecutive segments merged) of mazes h (B, rows+1, cols), v (B, rows, cols+1).

    Each run spans its cell edges plus half a thickness past both ends so corners close. origin_xy_m: (2,) or
    (B, 2). Returns (maze index (n,) int, centre_xy (n, 2) m, half_extent (n, 2) m), ordered by maze index.
    """
    h_walls, v_walls = np.asarray(h_walls, bool), np.asarray(v_walls, bool)
    if h_walls.ndim == 2:
        h_walls, v_walls = h_walls[None], v_walls[None]
    b = h_walls.shape[0]
    origin = np.broadcast_to(np.asarray(origin_xy_m, dtype=np.float64), (b, 2))
    t2 = 0.5 * wall_thickness_m
    # Horizontal runs: line = boundary row r (y = r*cell), run over columns.
    hb, hr, hc0, hc1 = _wall_runs(h_walls)
    h_center = np.stack([(hc0 + hc1 + 1) * 0.5 * cell_m, hr * cell_m], axis=-1) + origin[hb]
    h_half = np.stack([(hc1 - hc0 + 1) * 0.5 * cell_m + t2, np.full(hb.shape, t2)], axis=-1)
    # Vertical runs: line = boundary column c (x = c*cell), run over rows.
    vb, vc, vr0, vr1 = _wall_runs(np.swapaxes(v_walls, 1, 2))
    v_center = np.stack([vc * cell_m, (vr0 + vr1 + 1) * 0.5 * cell_m], axis=-1) + origin[vb]
    v_half = np.stack([np.full(vb.shape, t2), (vr1 - vr0 + 1) * 0.5 * cell_m + t2], axis=-1)
    idx = np.concatenate([hb, vb])
    order = np.argsort(idx, kind="stable")
    center = np.concatenate([h_center, v_center])[order]
    half = np.concatenate([h_half, v_half])[order]
    return idx[order], center, half


def maze_obstacles(
    walls: Walls,
    cell_m: float = DEFAULT_CELL_M,
    wall_thickness_m: float = DEFAULT_WALL_THICKNESS_M,
    wall_height_m: float = DEFAULT_WALL_HEIGHT_M,
    origin_xy_m: Sequence[float] = (0.0, 0.0),
) -> list[Box]:
    """One box (yaw 0) per merged wall run of one maze; origin_xy_m is the maze's lower-left corner, m."""
    _, center, half = maze_wall_boxes(walls[0], walls[1], cell_m, wall_thickness_m, origin_xy_m)
    return [Box((float(c[0]), float(c[1])), (float(e[0]), float(e[1])), 0.0, float(wall_height_m))
            for c, e in zip(center, half)]


def cell_center_xy(cells: np.ndarray, cell_m: float = DEFAULT_CELL_M,
                   origin_xy_m: np.ndarray | Sequence[float] = (0.0, 0.0)) -> np.ndarray:
    """World (x, y) m (..., 2) of the centres of cells (..., 2) given as (row, col)."""
    cells = np.asarray(cells)
    xy = np.stack([(cells[..., 1] + 0.5) * cell_m, (cells[..., 0] + 0.5) * cell_m], axis=-1)
    return xy + np.asarray(origin_xy_m, dtype=np.float64)


def sample_spawn_goals(
    h_walls: np.ndarray,
    v_walls: np.ndarray,
    rng: np.random.Generator | int | None,
    min_path_cells: int = DEFAULT_MIN_PATH_CELLS,
    max_path_cells: int = DEFAULT_MAX_PATH_CELLS,
    max_tries: int = 100,
) -> tuple[np.ndarray, np.ndarray]:
    """Batched spawn and goal cells (B, 2) (row, col) with maze path length in [min_path_cells, max_path_cells].

    Spawn is uniform over cells; the goal is uniform over the cells at an admissible path length from it
    (spawns without any are redrawn). h_walls (B, rows+1, cols), v_walls (B, rows, cols+1).
    """
    if not 0 <= min_path_cells <= max_path_cells:
        raise ValueError(f"need 0 <= min_path_cells <= max_path_cells, got {min_path_cells}, {max_path_cells}")
    rng = as_rng(rng)
    h_walls, v_walls = np.asarray(h_walls, bool), np.asarray(v_walls, bool)
    b, rows, cols = h_walls.shape[0], h_walls.shape[1] - 1, h_walls.shape[2]
    spawn = np.zeros((b, 2), dtype=np.int64)
    goal = np.zeros((b, 2), dtype=np.int64)
    todo = np.arange(b)
    for _ in range(max_tries):
        k = todo.size
        s = rng.integers(0, rows * cols, size=k)
        s_cell = np.stack(np.divmod(s, cols), axis=-1)
        dist = grid_distances(np.ones((k, rows, cols), bool), s_cell, h_walls[todo], v_walls[todo],
                              max_steps=max_path_cells)
        ok = (dist >= min_path_cells) & (dist <= max_path_cells)
        keys = np.where(ok.reshape(k, -1), rng.random((k, rows * cols)), -1.0)
        g = keys.argmax(axis=1)
        found = ok.reshape(k, -1)[np.arange(k), g]
        spawn[todo[found]] = s_cell[found]
        goal[todo[found]] = np.stack(np.divmod(g[found], cols), axis=-1)
        todo = todo[~found]
        if todo.size == 0:
            return spawn, goal
    raise ValueError(f"no spawn/goal pair with path length in [{min_path_cells}, {max_path_cells}] cells "
                     f"found in {todo.size} maze(s) after {max_tries} tries; widen the bounds")


def sample_spawn_goal(
    walls: Walls,
    rng: np.random.Generator | int | None,
    min_path_cells: int = DEFAULT_MIN_PATH_CELLS,
    max_path_cells: int = DEFAULT_MAX_PATH_CELLS,
) -> tuple[tuple[int, int], tuple[int, int]]:
    """Spawn cell and goal cell (row, col) of one maze whose maze path length lies in [min, max] cells."""
    _maze_shape(walls)
    s, g = sample_spawn_goals(np.asarray(walls[0])[None], np.asarray(walls[1])[None], rng,
                              min_path_cells, max_path_cells)
    return (int(s[0, 0]), int(s[0, 1])), (int(g[0, 0]), int(g[0, 1]))
