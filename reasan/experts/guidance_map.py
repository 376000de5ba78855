"""The map expert's guidance over a layout's ground truth: an occupancy grid of the static obstacles inflated by a
clearance, 4-connected Dijkstra (BFS) distances to each goal, and a way back onto the field from the inflated band.

The inflation keeps the path off the walls (the robot's half length plus a margin), but the robot still enters
the band (the shield pushes it, corners are tight): there, and in any free cell that the inflated grid cuts off,
the distance continues outwards from the reached cells (a BFS over the cells not inside an obstacle) and each
such cell points back the way it was reached, so the robot leaves the band instead of losing its guidance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from reasan.errors import ReasanError
from reasan.scene.guidance import BatchedGuidance, directions_from_distances, grid_distances
from reasan.scene.layouts import BOX, ObstacleLayout, footprint_distance


@dataclass
class GuidanceMapCfg:
    cell_m: float = 0.25
    inflate_m: float = 0.65
    """Cells whose centre is this close to a static footprint are off the path: the robot's half length (~0.35 m)
    plus room for the sideways drift of a slow turn (0.5 m collided more in Maze and ScaSparse); a 1.75 m maze
    corridor keeps its middle cells."""
    blocked_m: float = 0.05
    """Cells whose centre is this close are inside an obstacle: not even the way back leads through them."""
    margin_m: float = 2.0
    """Grid border beyond the obstacles, spawn and goals."""


def check_cfg(cfg: GuidanceMapCfg) -> None:
    if not cfg.cell_m > 0.0:
        raise ReasanError(f"guidance map: cell_m={cfg.cell_m} must be positive")
    if not cfg.inflate_m >= cfg.blocked_m >= 0.0:
        raise ReasanError(f"guidance map: need inflate_m >= blocked_m >= 0 (got {cfg.inflate_m}, {cfg.blocked_m})")


_NEIGHBOURS = (((slice(None), slice(1, None), slice(None)), (slice(None), slice(None, -1), slice(None)), (0.0, -1.0)),
               ((slice(None), slice(None, -1), slice(None)), (slice(None), slice(1, None), slice(None)), (0.0, 1.0)),
               ((slice(None), slice(None), slice(1, None)), (slice(None), slice(None), slice(None, -1)), (-1.0, 0.0)),
               ((slice(None), slice(None), slice(None, -1)), (slice(None), slice(None), slice(1, None)), (1.0, 0.0)))
"""(cells, their neighbours, the move from a cell to that neighbour (x, y)) for the four 4-connected neighbours."""


def escape_field(dist: np.ndarray, open_cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distance (B, H, W), direction (B, H, W, 2)): the descent of dist, with its unreached open cells filled by a
    BFS out of the reached cells: each gets 1 + the value of the cell it is first reached from and the move there
    (so the way out of the band leads straight back onto the field, not along the band).

    dist (B, H, W) int from grid_distances (-1 unreached); open_cells (B, H, W) bool cells the robot can stand in."""
    out, direction = dist.copy(), directions_from_distances(dist)
    big = np.iinfo(out.dtype).max
    while True:
        known = np.where(out >= 0, out, big)
        best, move = np.full_like(out, big), np.zeros(out.shape + (2,), dtype=np.float32)
        for cells, neighbours, step in _NEIGHBOURS:
            lower = known[neighbours] < best[cells]
            best[cells] = np.where(lower, known[neighbours], best[cells])
            move[cells] = np.where(lower[..., None], np.asarray(step, dtype=np.float32), move[cells])
        new = open_cells & (out < 0) & (best < big)
        if not new.any():
            return out, direction
        out[new] = best[new] + 1
        direction[new] = move[new]


def _aabb_half_m(layout: ObstacleLayout) -> torch.Tensor:
    """(N, K, 2) half sizes of each footprint's axis-aligned bounding box, m."""
    half = layout.half_extent_m
    c, s = torch.cos(layout.yaw_rad).abs(), torch.sin(layout.yaw_rad).abs()
    box = torch.stack([c * half[..., 0] + s * half[..., 1], s * half[..., 0] + c * half[..., 1]], dim=-1)
    return torch.where((layout.kind == BOX)[..., None], box, half[..., :1].expand_as(half))


def _clearance_grid(layout: ObstacleLayout, cell_m: float, origin_xy_m: np.ndarray, shape: tuple[int, int],
                    within_m: float) -> np.ndarray:
    """(N, H, W) distance, m, from each cell centre to the nearest static footprint, exact up to within_m (+inf
    beyond); origin_xy_m (N, 2). Each obstacle fills only the cells of its bounding box grown by within_m (a maze's
    ~800 walls against every cell would take minutes)."""
    h, w = shape
    out = np.full((layout.num_worlds, h, w), np.inf, dtype=np.float32)
    static = (layout.active & ~layout.dynamic).numpy()
    lo = ((layout.center_xy_m - _aabb_half_m(layout) - within_m).numpy() - origin_xy_m[:, None]) / cell_m
    hi = ((layout.center_xy_m + _aabb_half_m(layout) + within_m).numpy() - origin_xy_m[:, None]) / cell_m
    for i, k in zip(*np.nonzero(static)):
        c0, r0 = np.clip(np.floor(lo[i, k]).astype(int), 0, (w, h))
        c1, r1 = np.clip(np.ceil(hi[i, k]).astype(int), 0, (w, h))
        if c1 <= c0 or r1 <= r0:
            continue
        xs = torch.as_tensor(origin_xy_m[i, 0] + (np.arange(c0, c1) + 0.5) * cell_m, dtype=torch.float32)
        ys = torch.as_tensor(origin_xy_m[i, 1] + (np.arange(r0, r1) + 0.5) * cell_m, dtype=torch.float32)
        yaw = layout.yaw_rad[i, k]
        d = footprint_distance(xs[None, :] - layout.center_xy_m[i, k, 0], ys[:, None] - layout.center_xy_m[i, k, 1],
                               layout.kind[i, k] == BOX, torch.cos(yaw), torch.sin(yaw), layout.half_extent_m[i, k, 0],
                               layout.half_extent_m[i, k, 1])
        np.minimum(out[i, r0:r1, c0:c1], d.numpy(), out=out[i, r0:r1, c0:c1])
    return out


def layout_guidance(layout: ObstacleLayout, targets_w: torch.Tensor, cfg: GuidanceMapCfg) -> BatchedGuidance:
    """Guidance of N worlds x T targets (entry w * T + t) over each world's static obstacles, in the layout's
    frame: layout (N, K) with the robots' spawns inside it, targets_w (N, T, 2) m."""
    check_cfg(cfg)
    n, t = targets_w.shape[:2]
    lay = layout.select(torch.arange(n))
    static = lay.active & ~lay.dynamic
    half, far = _aabb_half_m(lay), torch.tensor(math.inf)
    lo = torch.minimum(torch.where(static[..., None], lay.center_xy_m - half, far).amin(1), targets_w.amin(1).clamp(max=0.0))
    hi = torch.maximum(torch.where(static[..., None], lay.center_xy_m + half, -far).amax(1), targets_w.amax(1).clamp(min=0.0))
    origin = (lo - cfg.margin_m).numpy().astype(np.float64)
    cells = np.ceil(((hi - lo).amax(0) + 2 * cfg.margin_m).numpy() / cfg.cell_m).astype(int)  # (x, y)
    shape = (int(cells[1]), int(cells[0]))
    clearance = _clearance_grid(lay, cfg.cell_m, origin, shape, cfg.inflate_m)
    occ, blocked = clearance <= cfg.inflate_m, clearance <= cfg.blocked_m
    origin_e = np.repeat(origin, t, axis=0)
    goal_cell = np.floor((targets_w.reshape(-1, 2).numpy()[:, ::-1] - origin_e[:, ::-1]) / cfg.cell_m).astype(np.int64)
    occ = np.repeat(occ, t, axis=0)
    occ[np.arange(n * t), goal_cell[:, 0], goal_cell[:, 1]] = False  # a goal near a wall stays reachable
    dist, direction = escape_field(grid_distances(~occ, goal_cell), np.repeat(~blocked, t, axis=0))
    return BatchedGuidance(torch.from_numpy(direction), torch.from_numpy(dist), cfg.cell_m, torch.from_numpy(origin_e))
