"""The evaluation scenes (paper Sec. IV): ScaSparse, ScaDense, DyMaze and Hold, built from the layouts and the
generators of reasan.scene.layouts (same conventions: seeded, CPU tensors, world-frame metres)."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import torch

from reasan.scene import maze as mz
from reasan.scene.guidance import grid_distances
from reasan.scene.layouts import (BOX, CYLINDER, ObstacleLayout, _box_surface_distance, _dynamic_radius, _dynamic_slots,
                                  _maze_scene, _pack)


def poisson_disc(lo_xy: Sequence[float], hi_xy: Sequence[float], min_spacing_m: float,
                 rng: np.random.Generator, candidates: int = 30) -> np.ndarray:
    """Poisson-disc points (P, 2) in the rectangle [lo, hi], m, pairwise >= min_spacing_m apart (Bridson's
    algorithm: grow from active points, `candidates` annulus samples each, background grid of r / sqrt(2))."""
    lo, hi = np.asarray(lo_xy, np.float64), np.asarray(hi_xy, np.float64)
    r = float(min_spacing_m)
    cs = r / math.sqrt(2.0)
    shape = np.maximum(np.ceil((hi - lo) / cs).astype(int), 1)
    grid = -np.ones((shape[1], shape[0]), dtype=np.int64)  # [row (y), col (x)] -> point index
    pts = [lo + rng.random(2) * (hi - lo)]

    def cell(p):
        j = np.minimum(((p[..., 0] - lo[0]) / cs).astype(int), shape[0] - 1)
        i = np.minimum(((p[..., 1] - lo[1]) / cs).astype(int), shape[1] - 1)
        return i, j

    i0, j0 = cell(pts[0])
    grid[i0, j0] = 0
    active = [0]
    off = np.arange(-2, 3)
    while active:
        a = active[int(rng.integers(len(active)))]
        ang = rng.uniform(0, 2 * math.pi, candidates)
        rad = r * np.sqrt(rng.uniform(1.0, 4.0, candidates))  # area-uniform in the annulus [r, 2r]
        cand = pts[a] + np.stack([np.cos(ang), np.sin(ang)], axis=-1) * rad[:, None]
        inside = ((cand >= lo) & (cand <= hi)).all(axis=1)
        placed = False
        for p in cand[inside]:
            ci, cj = cell(p)
            ii = np.clip(ci + off, 0, shape[1] - 1)
            jj = np.clip(cj + off, 0, shape[0] - 1)
            near = grid[np.ix_(ii, jj)].ravel()
            near = near[near >= 0]
            if near.size and (np.hypot(*(np.asarray(pts)[near] - p).T) < r).any():
                continue
            grid[ci, cj] = len(pts)
            active.append(len(pts))
            pts.append(p)
            placed = True
            break
        if not placed:
            active.remove(a)
    return np.asarray(pts)


def _place_dynamic(static: ObstacleLayout, dyn_half: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                   keep_away_xy: np.ndarray, keep_away_m: float, rng: np.random.Generator,
                   margin_m: float = 0.1, candidates: int = 64) -> np.ndarray:
    """Initial centres (N, D, 2) for dynamic obstacles of circumradius dyn_half (N, D) inside [lo, hi] (N, 2):
    clear of static footprints by margin_m, of earlier dynamic ones, and >= keep_away_m from keep_away_xy
    (N, P, 2). Vectorised rejection sampling over worlds; falls back to the most clear candidate."""
    n, d = dyn_half.shape
    out = np.zeros((n, d, 2))
    for k in range(d):
        cand = lo[:, None] + rng.random((n, candidates, 2)) * (hi - lo)[:, None]
        clear = static.signed_distance(torch.as_tensor(cand, dtype=torch.float32)).numpy() - dyn_half[:, k:k + 1]
        away = np.hypot(*(cand[:, :, None] - keep_away_xy[:, None]).transpose(3, 0, 1, 2)).min(axis=-1) - keep_away_m
        score = np.minimum(clear - margin_m, away)
        for j in range(k):
            gap = np.hypot(*(cand - out[:, j:j + 1]).transpose(2, 0, 1)) - dyn_half[:, j:j + 1] - dyn_half[:, k:k + 1]
            score = np.minimum(score, gap - margin_m)
        ok = score >= 0
        best = np.where(ok.any(axis=1), ok.argmax(axis=1), score.argmax(axis=1))
        out[:, k] = cand[np.arange(n), best]
    return out


def _sca(num_worlds: int, seed: int, min_spacing_m: float, area_m: float, goal_dist_m: tuple[float, float],
         clear_m: float, num_dynamic: int, size_m: tuple[float, float], height_m: tuple[float, float],
         box_prob: float, max_static: int | None):
    rng = np.random.default_rng(seed)
    n = int(num_worlds)
    dist = rng.uniform(*goal_dist_m, size=n)
    heading = rng.uniform(-math.pi, math.pi, size=n)
    spawn = np.zeros((n, 2))
    goal = np.stack([dist * np.cos(heading), dist * np.sin(heading)], axis=-1)
    mid = 0.5 * (spawn + goal)
    lo, hi = mid - 0.5 * area_m, mid + 0.5 * area_m
    worlds, kinds, centers, halves, yaws, heights = [], [], [], [], [], []
    for i in range(n):
        p = poisson_disc(lo[i], hi[i], min_spacing_m, rng)
        m = p.shape[0]
        kind = np.where(rng.random(m) < box_prob, BOX, CYLINDER)
        half = np.repeat(rng.uniform(*size_m, size=m)[:, None], 2, axis=1)
        yaw = np.where(kind == BOX, rng.uniform(-math.pi, math.pi, size=m), 0.0)
        ends = np.stack([spawn[i], goal[i]])  # (2, 2)
        box_d = _box_surface_distance(ends[:, None], p[None], half[None], yaw[None])
        cyl_d = np.hypot(*(ends[:, None] - p[None]).transpose(2, 0, 1)) - half[None, :, 0]
        sd = np.where(kind[None] == BOX, box_d, cyl_d).min(axis=0)
        keep = sd >= clear_m
        worlds.append(np.full(keep.sum(), i))
        kinds.append(kind[keep])
        centers.append(p[keep])
        halves.append(half[keep])
        yaws.append(yaw[keep])
        heights.append(rng.uniform(*height_m, size=m)[keep])
    cat = np.concatenate
    static = _pack(n, cat(worlds), cat(kinds), cat(centers), cat(halves), cat(yaws), cat(heights),
                   max_static, rng)
    ends = np.stack([spawn, goal], axis=1)
    dyn = _dynamic_slots(np.full(n, num_dynamic), np.zeros((n, num_dynamic, 2)), rng)
    pos = _place_dynamic(static, _dynamic_radius(dyn), lo, hi, ends, max(2.0, clear_m + 0.5), rng)
    dyn.center_xy_m.copy_(torch.as_tensor(pos, dtype=torch.float32))
    layout = ObstacleLayout.cat_slots([static, dyn])
    return layout, torch.as_tensor(spawn, dtype=torch.float32), torch.as_tensor(goal, dtype=torch.float32)


def scasparse(
    num_worlds: int,
    seed: int,
    min_spacing_m: float = 2.5,
    area_m: float = 18.0,
    goal_dist_m: tuple[float, float] = (10.0, 15.0),
    clear_m: float = 0.8,
    num_dynamic: int = 3,
    size_m: tuple[float, float] = (0.15, 0.3),
    height_m: tuple[float, float] = (1.0, 1.5),
    box_prob: float = 0.5,
    max_static: int | None = None,
) -> tuple[ObstacleLayout, torch.Tensor, torch.Tensor]:
    """Sparse static clutter: Poisson-disc (min_spacing_m centre spacing) cylinders/boxes + dynamic obstacles.

    Start at the origin, goal at distance U(goal_dist_m) in a random direction; obstacles fill an area_m square
    centred on their midpoint. Each obstacle is a box with probability box_prob (random yaw) else a cylinder,
    radius / half edge U(size_m), height U(height_m). Static obstacles whose footprint comes within clear_m of
    the start or goal are dropped. num_dynamic active dynamic slots (DYNAMIC_SHAPES, height 1.5 m) start in the
    area clear of the static ones and >= max(2, clear_m + 0.5) m from start and goal.
    Returns (layout, spawn_xy (N, 2), goal_xy (N, 2)), m.
    """
    return _sca(num_worlds, seed, min_spacing_m, area_m, goal_dist_m, clear_m, num_dynamic, size_m, height_m,
                box_prob, max_static)


def scadense(
    num_worlds: int,
    seed: int,
    min_spacing_m: float = 1.4,
    area_m: float = 18.0,
    goal_dist_m: tuple[float, float] = (10.0, 15.0),
    clear_m: float = 0.8,
    num_dynamic: int = 3,
    size_m: tuple[float, float] = (0.15, 0.3),
    height_m: tuple[float, float] = (1.0, 1.5),
    box_prob: float = 0.5,
    max_static: int | None = None,
) -> tuple[ObstacleLayout, torch.Tensor, torch.Tensor]:
    """Dense static clutter: as `scasparse` with 1.4 m Poisson-disc spacing (narrowest gaps ~0.55 m)."""
    return _sca(num_worlds, seed, min_spacing_m, area_m, goal_dist_m, clear_m, num_dynamic, size_m, height_m,
                box_prob, max_static)


def dymaze(
    num_worlds: int,
    seed: int,
    rows: int = 20,
    cols: int = 20,
    cell_m: float = mz.DEFAULT_CELL_M,
    num_dynamic: int = 4,
    min_path_cells: int = mz.DEFAULT_MIN_PATH_CELLS,
    max_path_cells: int = mz.DEFAULT_MAX_PATH_CELLS,
    dynamic_min_cells: int = 2,
    wall_thickness_m: float = mz.DEFAULT_WALL_THICKNESS_M,
    wall_height_m: float = mz.DEFAULT_WALL_HEIGHT_M,
    max_static: int | None = None,
) -> tuple[ObstacleLayout, torch.Tensor, torch.Tensor, list[mz.Walls]]:
    """Dynamic maze: a perfect maze (as maze_layout, 20 x 20 cells by default to keep K near 200) + dynamic slots.

    num_dynamic trailing dynamic slots start at the centres of distinct random cells whose maze path length from
    the spawn is in [dynamic_min_cells, max_path_cells + 2], excluding the goal cell (slots stay kind -1 if too
    few such cells exist). Returns (layout, spawn_xy (N, 2), goal_xy (N, 2), [(h_walls, v_walls)] per world).
    """
    rng = np.random.default_rng(seed)
    n = int(num_worlds)
    static, h, v, origin, s, g = _maze_scene(n, rng, rows, cols, cell_m, wall_thickness_m, wall_height_m,
                                             min_path_cells, max_path_cells, max_static)
    dist = grid_distances(np.ones((n, rows, cols), bool), s, h, v, max_steps=max_path_cells + 2)
    ok = dist >= dynamic_min_cells
    ok[np.arange(n), g[:, 0], g[:, 1]] = False
    ok = ok.reshape(n, -1)
    keys = np.where(ok, rng.random(ok.shape), 2.0)
    pick = np.argsort(keys, axis=1)[:, :num_dynamic]
    num_active = np.minimum(ok.sum(axis=1), num_dynamic)
    cells = np.stack(np.divmod(pick, cols), axis=-1)
    dyn = _dynamic_slots(num_active, mz.cell_center_xy(cells, cell_m, origin), rng)
    spawn = torch.as_tensor(mz.cell_center_xy(s, cell_m, origin), dtype=torch.float32)
    goal = torch.as_tensor(mz.cell_center_xy(g, cell_m, origin), dtype=torch.float32)
    return ObstacleLayout.cat_slots([static, dyn]), spawn, goal, [(h[i], v[i]) for i in range(n)]


def hold(
    num_worlds: int,
    seed: int,
    num_dynamic: tuple[int, int] = (2, 4),
    ring_m: tuple[float, float] = (2.0, 4.0),
    angle_jitter_rad: float = 0.3,
) -> tuple[ObstacleLayout, torch.Tensor, torch.Tensor]:
    """Hold position: no static obstacles; U{num_dynamic} active of num_dynamic[1] dynamic slots.

    Active obstacles start on a ring around the spawn (radius U(ring_m)) at evenly spread bearings with
    U(+-angle_jitter_rad) jitter, so they start apart. The goal is the spawn itself (the robot holds).
    Returns (layout, spawn_xy (N, 2) = 0, goal_xy (N, 2) = spawn), m.
    """
    rng = np.random.default_rng(seed)
    n, d = int(num_worlds), int(num_dynamic[1])
    count = rng.integers(num_dynamic[0], d + 1, size=n)
    base = rng.uniform(-math.pi, math.pi, size=(n, 1))
    ang = base + 2 * math.pi * np.arange(d)[None] / np.maximum(count, 1)[:, None]
    ang = ang + rng.uniform(-angle_jitter_rad, angle_jitter_rad, size=(n, d))
    rad = rng.uniform(*ring_m, size=(n, d))
    pos = np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=-1)
    layout = _dynamic_slots(count, pos, rng)
    spawn = torch.zeros(n, 2)
    return layout, spawn, spawn.clone()
