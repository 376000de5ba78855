"""Named scenes for pictures and evaluation, parameterised by reasan/cfg/scenes/<name>.toml.

Each TOML names a generator of reasan.scene.layouts and its keyword arguments; ``make_scene`` builds the
layout with its spawn, goal and guidance field.
"""

from __future__ import annotations

import inspect
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from reasan.errors import ReasanError
from reasan.scene import layouts
from reasan.scene.generators import generator as scene_generator
from reasan.scene.guidance import GuidanceField, occupancy_grid
from reasan.scene.layouts import ObstacleLayout

SCENE_CFG_DIR = Path(__file__).resolve().parents[1] / "cfg" / "scenes"
SCENES = ("softchase", "scatter", "maze", "scasparse", "scadense", "dymaze", "hold", "office")
MESH_SCENES = ("office",)
"""Scene files of reasan.scene.mesh_scene (a mesh and its routes) rather than of a generator."""
GUIDE_CELL_M = 0.5
"""Cell of the guidance grid of open scenes (mazes use their own cells)."""


@dataclass
class Scene:
    name: str
    layout: ObstacleLayout
    spawn_xy: np.ndarray
    goal_xy: np.ndarray | None
    guidance: GuidanceField | None
    view_side_m: float


def scene_cfg(name: str) -> dict:
    if name not in SCENES:
        raise ReasanError(f"unknown scene {name!r}; valid scenes: {', '.join(SCENES)}")
    return tomllib.loads((SCENE_CFG_DIR / f"{name}.toml").read_text())


def _cell(xy, origin, cell_m) -> tuple[int, int]:
    return int((xy[1] - origin[1]) // cell_m), int((xy[0] - origin[0]) // cell_m)


def _open_guidance(layout: ObstacleLayout, goal: np.ndarray, side_m: float, center: np.ndarray) -> GuidanceField:
    n = int(np.ceil(side_m / GUIDE_CELL_M))
    origin = (center[0] - n * GUIDE_CELL_M / 2, center[1] - n * GUIDE_CELL_M / 2)
    occ = occupancy_grid(layout.select([0]), GUIDE_CELL_M, origin, (n, n), inflate_m=0.2)[0]
    goal_cell = _cell(goal, origin, GUIDE_CELL_M)
    occ[goal_cell] = False
    return GuidanceField(occ, GUIDE_CELL_M, origin, goal_cell)


def scene_generator_params(name: str, cfg: dict, overrides: dict | None = None) -> tuple:
    """The generator a scene file names and its keyword arguments ([params], then ``overrides``); a key the
    generator does not take is a one-line error listing the valid ones."""
    generator = scene_generator(cfg["generator"])
    params = {k: tuple(v) if isinstance(v, list) else v for k, v in {**cfg["params"], **(overrides or {})}.items()}
    valid = set(inspect.signature(generator).parameters) - {"num_worlds", "seed"}
    unknown = sorted(set(params) - valid)
    if unknown:
        raise ReasanError(f"scene {name!r}: unknown parameter(s) {', '.join(unknown)} in "
                          f"{SCENE_CFG_DIR / (name + '.toml')}; valid: {', '.join(sorted(valid))}")
    return generator, params


def make_scene(name: str, seed: int = 0, overrides: dict | None = None) -> Scene:
    """One world of the named scene; ``overrides`` replace entries of the TOML's [params]."""
    cfg = scene_cfg(name)
    if name in MESH_SCENES:
        raise ReasanError(f"scene {name!r} is a mesh scene, not an obstacle layout: read it with "
                          f"reasan.scene.mesh_scene.read_scene_file / load_mesh_scene, draw it with render")
    generator, params = scene_generator_params(name, cfg, overrides)
    out = generator(1, seed, **params)
    side = float(cfg["view_side_m"])
    if not isinstance(out, tuple):
        return Scene(name, out, np.zeros(2), None, None, side)
    layout, spawn, goal = out[0], out[1][0].numpy(), out[2][0].numpy()
    if len(out) == 4:  # mazes: guidance over the maze cells, blocked by its walls
        rows, cols, cell = params.get("rows", 40), params.get("cols", 40), params.get("cell_m", 1.75)
        origin = layouts.maze_origin_xy(rows, cols, cell)
        return Scene(name, layout, spawn, goal, GuidanceField.for_maze(out[3][0], _cell(goal, origin, cell), cell, origin),
                     side)
    if np.allclose(spawn, goal):  # hold: the goal is the start itself
        return Scene(name, layout, spawn, None, None, side)
    return Scene(name, layout, spawn, goal, _open_guidance(layout, goal, side, (spawn + goal) / 2), side)


def render_mesh_scene(path: Path, route: int = 0, size_px: int = 800) -> np.ndarray:
    """Top-down RGB picture of a mesh scene file: the scene, route ``route``'s spawn (with its rays, facing the
    goal) and goal."""
    from reasan.eval.topdown import View, render_scene
    from reasan.scene.mesh_scene import load_mesh_scene, read_scene_file

    file = read_scene_file(path)
    scene = load_mesh_scene(file.cfg)
    center = scene.bounds_m[:, :2].mean(axis=0)
    view = View((float(center[0]), float(center[1])), file.view_side_m, size_px)
    pick = file.routes[route % len(file.routes)] if file.routes else None
    spawn = np.asarray(pick.spawn_xy_m) if pick else center
    goal = np.asarray(pick.goal_xy_m) if pick else None
    yaw = float(np.arctan2(*(goal - spawn)[::-1])) if pick else 0.0
    img = render_scene(ObstacleLayout.empty(1, 1), view, spawn.tolist(), yaw, goal, mesh=scene)
    return _with_legend(img, view, f"{Path(path).stem} (route {route % max(len(file.routes), 1)})", goal=pick is not None,
                        guidance=False, dynamic=False)


def render(name: str, seed: int = 0, size_px: int = 800) -> np.ndarray:
    """Top-down RGB picture of the named scene (reasan.eval.topdown); a mesh scene shows route ``seed``."""
    from reasan.eval.topdown import View, render_scene

    if name in MESH_SCENES:
        scene_cfg(name)  # the name check
        return render_mesh_scene(SCENE_CFG_DIR / f"{name}.toml", seed, size_px)
    scene = make_scene(name, seed)
    if scene.goal_xy is None:
        center, yaw = scene.spawn_xy, 0.0
    else:
        center = (scene.spawn_xy + scene.goal_xy) / 2
        yaw = float(np.arctan2(*(scene.goal_xy - scene.spawn_xy)[::-1]))
    if scene.guidance is not None and scene.name in ("maze", "dymaze"):
        center = np.zeros(2)
    view = View(tuple(float(c) for c in center), scene.view_side_m, size_px)
    img = render_scene(scene.layout, view, scene.spawn_xy.tolist(), yaw, scene.goal_xy, scene.guidance)
    return _with_legend(img, view, f"{name} (seed {seed})", goal=scene.goal_xy is not None,
                        guidance=scene.guidance is not None, dynamic=bool(scene.layout.dynamic.any()))


def _with_legend(img: np.ndarray, view, title: str, goal: bool, guidance: bool, dynamic: bool) -> np.ndarray:
    """The colour key of what the picture shows, and its scale."""
    from reasan.eval.annotate import legend
    from reasan.eval.topdown import COLORS

    entries = [(COLORS["robot"], "robot (arrow: heading)"), (COLORS["static"], "static obstacle")]
    entries += [(COLORS["dynamic"], "moving obstacle (start pose)")] * dynamic
    entries += [(COLORS["goal"], "goal")] * goal
    entries += [(COLORS["ray"], "180 rays, 3 m range"), (COLORS["ray_hit"], "ray hit")]
    entries += [(COLORS["guide"], "guidance: path to the goal")] * guidance
    return legend(img, view, title, entries)
