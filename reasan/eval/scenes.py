"""Named scenes for pictures and evaluation: each returns a layout with its spawn, goal and guidance."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from reasan.errors import ReasanError
from reasan.scene import layouts
from reasan.scene.guidance import GuidanceField, occupancy_grid
from reasan.scene.layouts import ObstacleLayout

GUIDE_CELL_M = 0.5


@dataclass
class Scene:
    name: str
    layout: ObstacleLayout
    spawn_xy: np.ndarray
    goal_xy: np.ndarray | None
    guidance: GuidanceField | None
    side_m: float


def _cell(xy, origin, cell_m) -> tuple[int, int]:
    return int((xy[1] - origin[1]) // cell_m), int((xy[0] - origin[0]) // cell_m)


def _free_space_guidance(layout, goal, side_m, center) -> GuidanceField:
    n = int(np.ceil(side_m / GUIDE_CELL_M))
    origin = (center[0] - n * GUIDE_CELL_M / 2, center[1] - n * GUIDE_CELL_M / 2)
    occ = occupancy_grid(layout.select([0]), GUIDE_CELL_M, origin, (n, n), inflate_m=0.2)[0]
    goal_cell = _cell(goal, origin, GUIDE_CELL_M)
    occ[goal_cell] = False
    return GuidanceField(occ, GUIDE_CELL_M, origin, goal_cell)


def make_scene(name: str, seed: int = 0) -> Scene:
    if name == "softchase":
        lay = layouts.softchase_static(1, seed)
        return Scene(name, lay, np.zeros(2), None, None, 10.0)
    if name == "scatter":
        lay = layouts.scatter(1, seed)
        return Scene(name, lay, np.zeros(2), None, None, 12.5)
    if name in ("maze", "dymaze"):
        rows = 40 if name == "maze" else 20
        lay, spawn, goal, walls = (layouts.maze_layout(1, seed) if name == "maze" else layouts.dymaze(1, seed))
        cell = 1.75
        origin = layouts.maze_origin_xy(rows, rows, cell)
        spawn, goal = spawn[0].numpy(), goal[0].numpy()
        guide = GuidanceField.for_maze(walls[0], _cell(goal, origin, cell), cell, origin)
        return Scene(name, lay, spawn, goal, guide, rows * cell + 1.0)
    if name in ("scasparse", "scadense", "hold"):
        lay, spawn, goal = getattr(layouts, name)(1, seed)
        spawn, goal = spawn[0].numpy(), goal[0].numpy()
        if name == "hold":
            return Scene(name, lay, spawn, None, None, 10.0)
        center = (spawn + goal) / 2
        guide = _free_space_guidance(lay, goal, 20.0, center)
        return Scene(name, lay, spawn, goal, guide, 20.0)
    raise ReasanError(f"unknown scene {name!r}; valid scenes: {', '.join(SCENES)}")


SCENES = ("softchase", "scatter", "maze", "scasparse", "scadense", "dymaze", "hold")


def render(name: str, seed: int = 0, size_px: int = 800) -> np.ndarray:
    from reasan.eval.topdown import View, render_scene

    scene = make_scene(name, seed)
    center = tuple(scene.spawn_xy if scene.goal_xy is None else (scene.spawn_xy + scene.goal_xy) / 2)
    if name in ("maze", "dymaze"):
        center = (0.0, 0.0)
    yaw = 0.0 if scene.goal_xy is None else float(np.arctan2(*(scene.goal_xy - scene.spawn_xy)[::-1]))
    view = View(center, scene.side_m, size_px)
    return render_scene(scene.layout, view, torch.as_tensor(scene.spawn_xy).tolist(), yaw, scene.goal_xy, scene.guidance)
