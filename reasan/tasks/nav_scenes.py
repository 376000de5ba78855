"""The navigation task's static scenes: seeded banks of Scatter and Maze layouts with their (spawn, goal)
pairs and the Dijkstra guidance of each pair, built once per env."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from reasan.errors import ReasanError
from reasan.scene import maze as mz
from reasan.scene.guidance import BatchedGuidance, occupancy_grid
from reasan.scene.layouts import ObstacleLayout, _grid_cells, maze_layout, maze_origin_xy, scatter


@dataclass
class NavSceneCfg:
    scatter_fraction: float = 0.5
    """The first ceil(fraction * N) worlds are Scatter, the rest Maze (fixed per world)."""
    scatter_bank_size: int = 64
    maze_bank_size: int = 64
    """Distinct static layouts per env type (seeded; mazes are slow to generate)."""
    pairs_per_layout: int = 8
    """(spawn, goal) pairs per bank layout, each with its own guidance field; a reset draws one pair."""
    scatter_area_m: float = 21.25
    scatter_cell_m: float = 1.25
    scatter_wall_prob: float = 0.3
    scatter_goal_dist_m: tuple[float, float] = (0.5, 7.0)
    """Straight spawn-goal distance of Scatter pairs (both free cell centres; the goal is not the spawn)."""
    spawn_clear_m: float = 0.45
    """A Scatter cell centre is free when no pillar is this close (the robot fits at any heading)."""
    scatter_guidance_subcells: int = 5
    """Scatter guidance cell = scatter_cell_m / this (odd: cell centres stay grid-cell centres); 0.25 m."""
    scatter_guidance_inflate_m: float = 0.15
    """Occupied guidance cells: centre within this of a pillar (about the robot's half width)."""
    maze_rows: int = mz.DEFAULT_ROWS
    maze_cols: int = mz.DEFAULT_COLS
    maze_cell_m: float = mz.DEFAULT_CELL_M
    maze_min_path_cells: int = mz.DEFAULT_MIN_PATH_CELLS
    maze_max_path_cells: int = mz.DEFAULT_MAX_PATH_CELLS
    goal_jitter_m: float = 0.25
    """U(+-) per axis per reset."""
    nearest_for_rays: int = 32
    """Rays and footprint contacts use each world's this-many nearest obstacles (exact footprint distance):
    exact for the 3 m actor rays; in Scatter about 10 % of the 6 m critic rays miss a pillar beyond ~3.5 m."""
    physics_static_radius_m: float = 8.0
    physics_max_static: int = 128
    """Physics only: the MuJoCo pool holds the nearest physics_max_static static obstacles within
    physics_static_radius_m of the spawn (+ the moving ones); rays still see every obstacle."""
    dynamic_shape: int = -1
    """>= 0 gives every moving obstacle this DYNAMIC_SHAPES entry."""




@dataclass
class SceneBank:
    """Static layouts of one env type and their (spawn, goal) pairs, each pair with a guidance entry.

    layout (L, S) in the layout frame; pair_layout (E,) long; spawn_xy / goal_xy (E, 2) m, layout frame;
    guidance: BatchedGuidance of E entries (layout frame)."""

    layout: ObstacleLayout
    pair_layout: torch.Tensor
    spawn_xy: torch.Tensor
    goal_xy: torch.Tensor
    guidance: BatchedGuidance

    @property
    def num_pairs(self) -> int:
        return int(self.pair_layout.numel())

    def padded(self, num_static: int) -> "SceneBank":
        extra = num_static - self.layout.max_obstacles
        if extra > 0:
            self.layout = ObstacleLayout.cat_slots([self.layout, ObstacleLayout.empty(self.layout.num_worlds, extra)])
        return self

    def to(self, device) -> "SceneBank":
        return SceneBank(self.layout.to(device), self.pair_layout.to(device), self.spawn_xy.to(device),
                         self.goal_xy.to(device), self.guidance.to(device))


def scatter_bank(cfg: NavSceneCfg, seed: int, device="cpu") -> SceneBank:
    """Scatter layouts, (spawn, goal) pairs among free cell centres within scatter_goal_dist_m, and guidance
    over an occupancy grid of scatter_cell_m / scatter_guidance_subcells cells (computed on ``device``)."""
    n, p = cfg.scatter_bank_size, cfg.pairs_per_layout
    static = scatter(n, seed, cell_m=cfg.scatter_cell_m, area_m=cfg.scatter_area_m, num_dynamic_max=0,
                     wall_prob=cfg.scatter_wall_prob)
    cells = _grid_cells(cfg.scatter_area_m, cfg.scatter_cell_m)
    lo = -0.5 * cells * cfg.scatter_cell_m
    ticks = lo + (np.arange(cells) + 0.5) * cfg.scatter_cell_m
    cx, cy = np.meshgrid(ticks, ticks)
    centres = np.stack([cx.ravel(), cy.ravel()], axis=-1)  # (C, 2)
    work = static.to(device)
    free = (work.signed_distance(torch.as_tensor(centres, dtype=torch.float32)) > cfg.spawn_clear_m).cpu().numpy()
    rng = np.random.default_rng(seed + 7919)
    dist = np.hypot(*(centres[:, None] - centres[None]).transpose(2, 0, 1))  # (C, C)
    ok_dist = (dist >= cfg.scatter_goal_dist_m[0]) & (dist <= cfg.scatter_goal_dist_m[1])
    lay_idx, spawn_c, goal_c = [], [], []
    for i in range(n):  # bank-time only
        ok = free[i][:, None] & free[i][None, :] & ok_dist
        starts = np.nonzero(ok.any(axis=1))[0]
        if starts.size == 0:
            raise ReasanError("a Scatter layout has no free (spawn, goal) pair; lower env.scene.scatter_wall_prob")
        s = rng.choice(starts, size=p)
        g = np.array([rng.choice(np.nonzero(ok[k])[0]) for k in s])
        lay_idx.append(np.full(p, i)), spawn_c.append(s), goal_c.append(g)
    lay_idx, spawn_c, goal_c = (np.concatenate(a) for a in (lay_idx, spawn_c, goal_c))
    sub = cfg.scatter_guidance_subcells
    g_cell = cfg.scatter_cell_m / sub
    side = cells * sub
    occ = occupancy_grid(work, g_cell, (lo, lo), (side, side), inflate_m=cfg.scatter_guidance_inflate_m)
    occ = occ[lay_idx].copy()
    goal_xy = centres[goal_c]
    goal_cell = np.floor((goal_xy[:, ::-1] - lo) / g_cell).astype(np.int64)  # (row from y, col from x)
    occ[np.arange(occ.shape[0]), goal_cell[:, 0], goal_cell[:, 1]] = False  # a cell centre is free by construction
    guidance = BatchedGuidance.build(occ, goal_cell, g_cell, (lo, lo))
    f32 = lambda a: torch.as_tensor(a, dtype=torch.float32)  # noqa: E731
    return SceneBank(static, torch.as_tensor(lay_idx), f32(centres[spawn_c]), f32(goal_xy), guidance)


def maze_bank(cfg: NavSceneCfg, seed: int) -> SceneBank:
    """Mazes of maze_layout; pairs_per_layout (spawn, goal) cells per maze with maze_layout's path-length
    constraints (its own pair first); guidance over the maze cells with the walls blocking moves."""
    n, p = cfg.maze_bank_size, cfg.pairs_per_layout
    rows, cols, cell = cfg.maze_rows, cfg.maze_cols, cfg.maze_cell_m
    layout, spawn, goal, walls = maze_layout(n, seed, rows=rows, cols=cols, cell_m=cell,
                                             min_path_cells=cfg.maze_min_path_cells,
                                             max_path_cells=cfg.maze_max_path_cells)
    origin = np.asarray(maze_origin_xy(rows, cols, cell))
    to_cell = lambda xy: np.floor((np.asarray(xy)[:, ::-1] - origin[::-1]) / cell).astype(np.int64)  # noqa: E731
    h = np.stack([w[0] for w in walls])
    v = np.stack([w[1] for w in walls])
    spawn_c, goal_c = [to_cell(spawn)], [to_cell(goal)]
    if p > 1:
        s, g = mz.sample_spawn_goals(np.repeat(h, p - 1, axis=0), np.repeat(v, p - 1, axis=0),
                                     np.random.default_rng(seed + 104729), cfg.maze_min_path_cells,
                                     cfg.maze_max_path_cells)
        spawn_c.append(s), goal_c.append(g)
    # entry order: maze-major (maze i's pairs are i*p ... i*p + p - 1)
    spawn_c = np.concatenate([spawn_c[0][:, None]] + ([spawn_c[1].reshape(n, p - 1, 2)] if p > 1 else []), axis=1)
    goal_c = np.concatenate([goal_c[0][:, None]] + ([goal_c[1].reshape(n, p - 1, 2)] if p > 1 else []), axis=1)
    spawn_c, goal_c = spawn_c.reshape(-1, 2), goal_c.reshape(-1, 2)
    lay_idx = np.repeat(np.arange(n), p)
    guidance = BatchedGuidance.build(np.zeros((n * p, rows, cols), bool), goal_c, cell, origin,
                                     walls=(h[lay_idx], v[lay_idx]))
    f32 = lambda a: torch.as_tensor(a, dtype=torch.float32)  # noqa: E731
    return SceneBank(layout, torch.as_tensor(lay_idx), f32(mz.cell_center_xy(spawn_c, cell, origin)),
                     f32(mz.cell_center_xy(goal_c, cell, origin)), guidance)
