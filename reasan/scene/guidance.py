"""Occupancy-grid guidance: 4-connected shortest-path distances to a goal and the per-cell direction to follow.

Grid convention (shared with `reasan.scene.maze`): a grid of shape (H, Wd) is indexed [row, col]; row i
spans world y in [oy + i*cell_m, oy + (i+1)*cell_m), col j spans world x in [ox + j*cell_m, ox + (j+1)*cell_m),
where (ox, oy) = origin_xy_m is the lower-left corner of cell (0, 0). Directions are world-frame unit
vectors (x, y): +x = (1, 0) moves to col j+1, +y = (0, 1) moves to row i+1.

Optional wall-edge blocking uses the maze wall arrays: h_walls (H+1, Wd) bool, h_walls[i, j] is the edge at
y = oy + i*cell_m below cell (i, j); v_walls (H, Wd+1) bool, v_walls[i, j] is the edge at x = ox + j*cell_m
left of cell (i, j). A move between two cells is blocked where the edge between them is a wall.

Distances come from a breadth-first search from the goal (Dijkstra with unit edge cost), batched over grids
with numpy; distance -1 marks a cell that is occupied or cannot reach the goal.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np
import torch

if TYPE_CHECKING:
    from reasan.scene.layouts import ObstacleLayout

# Moves in tie-break order: (d_row, d_col) and the world direction (x, y) they correspond to.
_MOVES = ((0, 1), (0, -1), (1, 0), (-1, 0))
_MOVE_XY = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]], dtype=np.float32)

Walls = tuple[np.ndarray, np.ndarray]


def _open_edges(shape: tuple[int, int, int], h_walls: np.ndarray | None, v_walls: np.ndarray | None):
    """(open_up (B, H-1, Wd), open_right (B, H, Wd-1)) bool: may one move between rows i/i+1, cols j/j+1."""
    b, h, w = shape
    if h_walls is None:
        open_up = np.ones((b, max(h - 1, 0), w), dtype=bool)
    else:
        hw = np.broadcast_to(np.asarray(h_walls, dtype=bool), (b, h + 1, w))
        open_up = ~hw[:, 1:h, :]
    if v_walls is None:
        open_right = np.ones((b, h, max(w - 1, 0)), dtype=bool)
    else:
        vw = np.broadcast_to(np.asarray(v_walls, dtype=bool), (b, h, w + 1))
        open_right = ~vw[:, :, 1:w]
    return open_up, open_right


def grid_distances(
    free: np.ndarray,
    goal_cells: np.ndarray,
    h_walls: np.ndarray | None = None,
    v_walls: np.ndarray | None = None,
    max_steps: int | None = None,
) -> np.ndarray:
    """Batched 4-connected BFS path lengths (in cells) from each grid's goal cell over its free cells.

    free: (B, H, Wd) bool, True where a cell may be entered. goal_cells: (B, 2) int (row, col); the goal must be
    free. h_walls: (B, H+1, Wd) bool or None, v_walls: (B, H, Wd+1) bool or None (wall-edge blocking, see the
    module docstring; a single (H+1, Wd) / (H, Wd+1) pair broadcasts over B). max_steps: stop after this many
    BFS layers (cells farther away stay -1). Returns (B, H, Wd) int32 distances, -1 where not reached.
    """
    free = np.asarray(free, dtype=bool)
    if free.ndim != 3:
        raise ValueError(f"free must be (B, H, Wd), got shape {free.shape}")
    b, h, w = free.shape
    goal_cells = np.asarray(goal_cells, dtype=np.int64).reshape(b, 2)
    gr, gc = goal_cells[:, 0], goal_cells[:, 1]
    if ((gr < 0) | (gr >= h) | (gc < 0) | (gc >= w)).any():
        raise ValueError(f"goal cell outside the {h} x {w} grid: {goal_cells.tolist()}")
    bi = np.arange(b)
    if not free[bi, gr, gc].all():
        bad = np.nonzero(~free[bi, gr, gc])[0].tolist()
        raise ValueError(f"goal cell is occupied in grid(s) {bad}")
    open_up, open_right = _open_edges((b, h, w), h_walls, v_walls)

    dist = np.full((b, h, w), -1, dtype=np.int32)
    dist[bi, gr, gc] = 0
    frontier = np.zeros((b, h, w), dtype=bool)
    frontier[bi, gr, gc] = True
    limit = h * w if max_steps is None else int(max_steps)
    step = 0
    while step < limit and frontier.any():
        step += 1
        nxt = np.zeros_like(frontier)
        nxt[:, 1:, :] |= frontier[:, :-1, :] & open_up
        nxt[:, :-1, :] |= frontier[:, 1:, :] & open_up
        nxt[:, :, 1:] |= frontier[:, :, :-1] & open_right
        nxt[:, :, :-1] |= frontier[:, :, 1:] & open_right
        nxt &= free & (dist < 0)
        dist[nxt] = step
        frontier = nxt
    return dist


def directions_from_distances(
    dist: np.ndarray, h_walls: np.ndarray | None = None, v_walls: np.ndarray | None = None
) -> np.ndarray:
    """Per-cell unit direction (B, H, Wd, 2) float32 toward a neighbour one step closer to the goal.

    dist: (B, H, Wd) int from `grid_distances` (-1 unreachable, 0 goal). The neighbour must be reachable
    through an open edge; ties break in the order +x, -x, +y, -y. Zero at the goal and unreachable cells.
    """
    dist = np.asarray(dist)
    b, h, w = dist.shape
    open_up, open_right = _open_edges((b, h, w), h_walls, v_walls)
    chosen = np.full((b, h, w), -1, dtype=np.int64)
    for m, (dr, dc) in enumerate(_MOVES):
        nd = np.full((b, h, w), -1, dtype=dist.dtype)
        if dc == 1:
            nd[:, :, :-1] = np.where(open_right, dist[:, :, 1:], -1)
        elif dc == -1:
            nd[:, :, 1:] = np.where(open_right, dist[:, :, :-1], -1)
        elif dr == 1:
            nd[:, :-1, :] = np.where(open_up, dist[:, 1:, :], -1)
        else:
            nd[:, 1:, :] = np.where(open_up, dist[:, :-1, :], -1)
        hit = (dist > 0) & (nd >= 0) & (nd == dist - 1) & (chosen < 0)
        chosen[hit] = m
    out = np.zeros((b, h, w, 2), dtype=np.float32)
    has = chosen >= 0
    out[has] = _MOVE_XY[chosen[has]]
    return out


def _cell_lookup(points_xy: torch.Tensor, origin_xy: torch.Tensor, cell_m: float, h: int, w: int):
    """(row, col, inside) for points (k, 2) and per-point origins (k, 2) or (2,); NaN counts as outside."""
    rel = (points_xy - origin_xy) / cell_m
    inside = (rel[:, 0] >= 0) & (rel[:, 0] < w) & (rel[:, 1] >= 0) & (rel[:, 1] < h)
    rel = torch.where(inside[:, None], rel, torch.zeros_like(rel))
    col = rel[:, 0].floor().long().clamp_(0, w - 1)
    row = rel[:, 1].floor().long().clamp_(0, h - 1)
    return row, col, inside


def _walls_pair(walls: Walls | None):
    if walls is None:
        return None, None
    h_walls, v_walls = walls
    return np.asarray(h_walls, dtype=bool), np.asarray(v_walls, dtype=bool)


class GuidanceField:
    """Shortest-path guidance toward one goal cell on one occupancy grid.

    occupancy: (H, Wd) bool, True = blocked cell. cell_m: cell edge, m. origin_xy_m: world (x, y) of the
    lower-left corner of cell (0, 0), m. goal_cell: (row, col) of the goal (must be free). walls: optional
    maze wall arrays (h_walls (H+1, Wd), v_walls (H, Wd+1)) that block moves across wall edges.

    Attributes: `distance` (H, Wd) int32 numpy path length in cells (-1 unreachable/occupied);
    `direction` (H, Wd, 2) float32 torch world-frame unit direction (axis-aligned; zero at the goal and where
    unreachable). `lookup` maps world points to their cell's direction.
    """

    def __init__(
        self,
        occupancy: np.ndarray,
        cell_m: float,
        origin_xy_m: Sequence[float],
        goal_cell: Sequence[int],
        walls: Walls | None = None,
    ):
        occ = np.asarray(occupancy, dtype=bool)
        if occ.ndim != 2:
            raise ValueError(f"occupancy must be (H, Wd), got shape {occ.shape}")
        if cell_m <= 0:
            raise ValueError(f"cell_m must be positive, got {cell_m}")
        self.shape = occ.shape
        self.cell_m = float(cell_m)
        self.origin_xy_m = (float(origin_xy_m[0]), float(origin_xy_m[1]))
        self.goal_cell = (int(goal_cell[0]), int(goal_cell[1]))
        self.occupancy = occ
        h_walls, v_walls = _walls_pair(walls)
        if h_walls is not None and (h_walls.shape != (occ.shape[0] + 1, occ.shape[1])
                                    or v_walls.shape != (occ.shape[0], occ.shape[1] + 1)):
            raise ValueError(f"walls shapes {h_walls.shape}, {v_walls.shape} do not fit a {occ.shape} grid")
        self.walls = None if h_walls is None else (h_walls, v_walls)
        dist = grid_distances(~occ[None], np.array([self.goal_cell]), h_walls, v_walls)
        self.distance = dist[0]
        self.direction = torch.from_numpy(directions_from_distances(dist, h_walls, v_walls)[0])
        self._origin = torch.tensor(self.origin_xy_m, dtype=torch.float32)

    @classmethod
    def for_maze(cls, walls: Walls, goal_cell: Sequence[int], cell_m: float = 1.75,
                 origin_xy_m: Sequence[float] = (0.0, 0.0)) -> "GuidanceField":
        """Guidance over a maze's cell grid (all cells free, moves blocked by the maze walls)."""
        h_walls = np.asarray(walls[0], dtype=bool)
        rows, cols = h_walls.shape[0] - 1, h_walls.shape[1]
        return cls(np.zeros((rows, cols), dtype=bool), cell_m, origin_xy_m, goal_cell, walls)

    def to(self, device: torch.device | str) -> "GuidanceField":
        self.direction = self.direction.to(device)
        self._origin = self._origin.to(device)
        return self

    def cell_index(self, points_xy: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(row (N,), col (N,), inside (N,) bool) of world points (N, 2), m; row/col clamped where outside."""
        points_xy = torch.as_tensor(points_xy, dtype=torch.float32, device=self.direction.device)
        return _cell_lookup(points_xy.reshape(-1, 2), self._origin, self.cell_m, *self.shape)

    def lookup(self, points_xy: torch.Tensor) -> torch.Tensor:
        """World-frame unit direction (N, 2) at world points (N, 2), m; zero outside the grid."""
        row, col, inside = self.cell_index(points_xy)
        out = self.direction[row, col]
        return out * inside[:, None]


class BatchedGuidance:
    """Direction (and distance) grids of many (world, goal) entries sharing one grid shape and cell size.

    direction: (W, H, Wd, 2) float32 world-frame unit directions; distance: (W, H, Wd) int32 path length in
    cells (-1 unreachable); cell_m: cell edge, m; origin_xy_m: (W, 2) lower-left corner of each entry's cell
    (0, 0), m (a (2,) origin broadcasts). `lookup(ids, points)` reads entry ids[k] at points[k].
    """

    def __init__(self, direction: torch.Tensor, distance: torch.Tensor, cell_m: float,
                 origin_xy_m: torch.Tensor | Sequence[float]):
        if direction.ndim != 4 or direction.shape[-1] != 2:
            raise ValueError(f"direction must be (W, H, Wd, 2), got {tuple(direction.shape)}")
        self.direction = direction.to(torch.float32)
        self.distance = distance.to(torch.int32).to(self.direction.device)
        self.cell_m = float(cell_m)
        origin = torch.as_tensor(origin_xy_m, dtype=torch.float32, device=self.direction.device)
        self.origin_xy_m = origin.expand(direction.shape[0], 2).clone()

    @property
    def num_entries(self) -> int:
        return self.direction.shape[0]

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.direction.shape[1:3])

    @classmethod
    def build(
        cls,
        occupancy: np.ndarray,
        goal_cells: np.ndarray,
        cell_m: float,
        origin_xy_m: np.ndarray | Sequence[float] = (0.0, 0.0),
        walls: Sequence[Walls] | Walls | None = None,
    ) -> "BatchedGuidance":
        """Guidance for W entries on CPU with numpy.

        occupancy: (W, H, Wd) bool (or (H, Wd), shared by all entries); goal_cells: (W, 2) int (row, col);
        origin_xy_m: (W, 2) or (2,), m; walls: None, one (h_walls, v_walls) pair of numpy arrays (2-D: shared
        by all entries; 3-D: stacked per entry), or a sequence of W pairs (e.g. one maze per world).
        """
        goal_cells = np.asarray(goal_cells, dtype=np.int64).reshape(-1, 2)
        n = goal_cells.shape[0]
        occ = np.asarray(occupancy, dtype=bool)
        if occ.ndim == 2:
            occ = np.broadcast_to(occ, (n,) + occ.shape)
        if occ.shape[0] != n:
            raise ValueError(f"occupancy has {occ.shape[0]} grids for {n} goals")
        h_walls = v_walls = None
        if walls is not None:
            if isinstance(walls[0], np.ndarray):  # one (h_walls, v_walls) pair: shared (2-D) or stacked (3-D)
                h_walls, v_walls = (np.asarray(a, dtype=bool) for a in walls)
            else:
                h_walls = np.stack([np.asarray(wl[0], dtype=bool) for wl in walls])
                v_walls = np.stack([np.asarray(wl[1], dtype=bool) for wl in walls])
        dist = grid_distances(~occ, goal_cells, h_walls, v_walls)
        direction = directions_from_distances(dist, h_walls, v_walls)
        origin = np.broadcast_to(np.asarray(origin_xy_m, dtype=np.float32), (n, 2))
        return cls(torch.from_numpy(direction), torch.from_numpy(dist), cell_m, torch.from_numpy(origin.copy()))

    @classmethod
    def from_fields(cls, fields: Sequence[GuidanceField]) -> "BatchedGuidance":
        """Stack single fields (same grid shape and cell size) into one batch, entry k = fields[k]."""
        if not fields:
            raise ValueError("from_fields needs at least one GuidanceField")
        shape, cell = fields[0].shape, fields[0].cell_m
        if any(f.shape != shape or f.cell_m != cell for f in fields):
            raise ValueError("all fields must share grid shape and cell size")
        direction = torch.stack([f.direction.cpu() for f in fields])
        distance = torch.from_numpy(np.stack([f.distance for f in fields]))
        origin = torch.tensor([f.origin_xy_m for f in fields], dtype=torch.float32)
        return cls(direction, distance, cell, origin)

    def to(self, device: torch.device | str) -> "BatchedGuidance":
        self.direction = self.direction.to(device)
        self.distance = self.distance.to(device)
        self.origin_xy_m = self.origin_xy_m.to(device)
        return self

    def _cells(self, ids: torch.Tensor, points_xy: torch.Tensor):
        dev = self.direction.device
        ids = torch.as_tensor(ids, dtype=torch.long, device=dev).reshape(-1)
        points_xy = torch.as_tensor(points_xy, dtype=torch.float32, device=dev).reshape(-1, 2)
        if ids.shape[0] != points_xy.shape[0]:
            raise ValueError(f"{ids.shape[0]} ids for {points_xy.shape[0]} points")
        row, col, inside = _cell_lookup(points_xy, self.origin_xy_m[ids], self.cell_m, *self.shape)
        return ids, row, col, inside

    def lookup(self, world_ids: torch.Tensor, points_xy: torch.Tensor) -> torch.Tensor:
        """Direction (k, 2) of entry world_ids[k] (k,) at world point points_xy[k] (k, 2), m; zero outside."""
        ids, row, col, inside = self._cells(world_ids, points_xy)
        return self.direction[ids, row, col] * inside[:, None]

    def lookup_distance(self, world_ids: torch.Tensor, points_xy: torch.Tensor) -> torch.Tensor:
        """Path length to the goal in cells (k,) int32 at the points; -1 outside the grid or unreachable."""
        ids, row, col, inside = self._cells(world_ids, points_xy)
        d = self.distance[ids, row, col]
        return torch.where(inside, d, torch.full_like(d, -1))


def occupancy_grid(
    layout: "ObstacleLayout",
    cell_m: float,
    origin_xy_m: np.ndarray | Sequence[float],
    shape: tuple[int, int],
    inflate_m: float = 0.0,
    include_dynamic: bool = False,
) -> np.ndarray:
    """(N, H, Wd) bool occupancy of each world's layout sampled at cell centres.

    A cell is occupied when its centre lies within inflate_m (m) of an active obstacle footprint (static ones
    only unless include_dynamic). origin_xy_m: (2,) or (N, 2) lower-left corner of cell (0, 0), m.
    """
    h, w = shape
    n = layout.num_worlds
    cols, rows = np.meshgrid(np.arange(w), np.arange(h))
    local = np.stack([(cols + 0.5) * cell_m, (rows + 0.5) * cell_m], axis=-1).reshape(-1, 2)
    origin = np.broadcast_to(np.asarray(origin_xy_m, dtype=np.float64), (n, 2))
    pts = torch.as_tensor(local[None] + origin[:, None], dtype=torch.float32, device=layout.kind.device)
    occ = layout.occupied(pts, inflate_m=inflate_m, include_dynamic=include_dynamic)
    return occ.reshape(n, h, w).cpu().numpy()
