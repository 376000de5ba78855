"""The scenes of the navigation scenarios as batches of worlds, and the goal-direction command."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from reasan.eval.systems import ScenarioCfg
from reasan.scene.layouts import BOX, ObstacleLayout
from reasan.scene.mesh_scene import MeshScene

ROBOT_HALF_EXTENT_M = (0.35, 0.2)
ROBOT_HEIGHT_M = 0.5
"""The other robots as seen (and touched) by each robot in multirobot: a box of the Go2's footprint."""
ROUTE_CLEARANCE_M = 0.4
"""mesh: a route's spawn and goal must stand this far from the geometry (at base height)."""


@dataclass
class SceneBatch:
    """N worlds in their robot-centred frames (each robot spawns at its world origin): layout (N, K) = static
    block, then the dynamic block, then (multirobot) the other robots; goal_w (N, 2); offset_xy (N, 2) = the spawn
    in scene coordinates (scene xy = world xy + offset); motion legs (start, target (N, D, 2)) of the dynamic
    block; yaw0 (N,) initial headings; multirobot: group (N,) episode of each world and ends (N, 2, 2)."""

    name: str
    layout: ObstacleLayout
    num_static: int
    num_dynamic: int
    num_robot_slots: int
    goal_w: torch.Tensor
    offset_xy: torch.Tensor
    leg_start: torch.Tensor
    leg_target: torch.Tensor
    yaw0: torch.Tensor
    group: torch.Tensor
    ends_w: torch.Tensor
    mesh: MeshScene | None = None
    """mesh: the scene every world shares, seen from its spawn (scene xy = world xy + offset_xy)."""

    @property
    def num_worlds(self) -> int:
        return self.layout.num_worlds


def _generated(name: str, n: int, seed: int):
    from reasan.eval.scenes import scene_cfg, scene_generator_params

    generator, params = scene_generator_params(name, scene_cfg(name))
    return generator(n, seed, **params), params


def _sca_legs(pos: np.ndarray, spawn: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Targets (N, D, 2): each start mirrored through the spawn-goal line, at least 3 m away."""
    u = goal - spawn
    u = u / np.linalg.norm(u, axis=-1, keepdims=True).clip(min=1e-6)
    normal = np.stack([-u[:, 1], u[:, 0]], axis=-1)[:, None]  # (N, 1, 2)
    offset = ((pos - spawn[:, None]) * normal).sum(-1, keepdims=True)
    side = np.where(offset >= 0, 1.0, -1.0)
    return pos - normal * side * np.maximum(2.0 * np.abs(offset), 3.0)


def _corridor_legs(static: ObstacleLayout, pos: np.ndarray, radius: np.ndarray, cell_m: float,
                   rng: np.random.Generator, max_cells: int = 3) -> np.ndarray:
    """Targets (N, D, 2): the longest straight run (<= max_cells cells, random axis on ties) from each start
    cell centre that stays clear of every wall by the obstacle's radius + 0.1 m."""
    n, d = pos.shape[:2]
    dirs = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    fractions = np.linspace(0.0, 1.0, 12)
    best = pos.copy()
    best_len = np.zeros((n, d))
    for k in rng.permutation(4):
        for cells in range(1, max_cells + 1):
            end = pos + dirs[k] * cells * cell_m
            pts = pos[:, :, None] + (end - pos)[:, :, None] * fractions[None, None, :, None]  # (N, D, F, 2)
            sd = static.signed_distance(torch.as_tensor(pts.reshape(n, -1, 2), dtype=torch.float32),
                                        include_dynamic=False).numpy().reshape(n, d, -1)
            free = sd.min(axis=-1) > radius + 0.1
            longer = free & (cells > best_len)
            best = np.where(longer[..., None], end, best)
            best_len = np.where(longer, cells, best_len)
            if not free.any():
                break
    return best


def mesh_scene_path(cfg: ScenarioCfg):
    from reasan.eval.scenes import SCENE_CFG_DIR

    return cfg.mesh_scene if cfg.mesh_scene is not None else SCENE_CFG_DIR / "office.toml"


def mesh_routes(cfg: ScenarioCfg, n: int) -> tuple[MeshScene, np.ndarray, np.ndarray]:
    """The mesh scene and each world's (spawn, goal) (n, 2): episode i takes route i modulo the list. A route
    point too near the geometry is a one-line ReasanError."""
    from reasan.errors import ReasanError
    from reasan.raycast.bvh import StaticBvh, clearance_bvh
    from reasan.scene.mesh_scene import load_mesh_scene, read_scene_file

    path = mesh_scene_path(cfg)
    file = read_scene_file(path)
    scene = load_mesh_scene(file.cfg)
    if not file.routes:
        raise ReasanError(f"mesh scene {str(path)!r} names no routes (routes = [[[spawn x, y], [goal x, y]], ...])")
    points = torch.tensor([p for r in file.routes for p in (r.spawn_xy_m, r.goal_xy_m)], dtype=torch.float32)
    clear = clearance_bvh(torch.cat([points, torch.full((len(points), 1), 0.3)], dim=1),
                          StaticBvh.shared(scene.soup(), torch.zeros(len(points), 2)), max_m=10.0)
    for i, c in enumerate(clear.tolist()):
        if c < ROUTE_CLEARANCE_M:
            raise ReasanError(f"mesh scene {str(path)!r}: route {i // 2}'s {('spawn', 'goal')[i % 2]} "
                              f"{tuple(points[i].tolist())} is {c:.2f} m from the geometry (< {ROUTE_CLEARANCE_M} m)")
    pick = [file.routes[i % len(file.routes)] for i in range(n)]
    return scene, np.array([r.spawn_xy_m for r in pick]), np.array([r.goal_xy_m for r in pick])


def _robot_block(n: int, slots: int) -> ObstacleLayout:
    block = ObstacleLayout.empty(n, slots, dynamic=True)
    block.kind[:] = BOX
    block.half_extent_m[:] = torch.tensor(ROBOT_HALF_EXTENT_M)
    block.height_m[:] = ROBOT_HEIGHT_M
    return block


def scene_batch(cfg: ScenarioCfg, seed: int) -> SceneBatch:
    """The worlds of one seed of ``cfg.scenario`` (seeded: every system sees the same scenes and headings)."""
    name, e = cfg.scenario, cfg.episodes
    rng = np.random.default_rng(seed + 7_919)
    mesh = None
    if name == "mesh":
        mesh, spawn, goal = mesh_routes(cfg, e)
        layout = ObstacleLayout.empty(e, 1)  # every obstacle is the mesh's; one unused slot keeps shapes non-empty
        num_static, num_dyn, legs = 1, 0, np.zeros((e, 0, 2))
        group = torch.arange(e)
        yaw0 = rng.uniform(-math.pi, math.pi, size=e)
    elif name == "multirobot":
        r = cfg.robots
        n = e * r
        half_l = cfg.multirobot_length_m / 2.0
        spawn, goal = np.zeros((n, 2)), np.zeros((n, 2))
        for ep in range(e):
            for side in (0, 1):
                members = list(range(side, r, 2))
                for m, robot in enumerate(members):
                    y = (m - (len(members) - 1) / 2.0) * 1.5 + rng.uniform(-0.3, 0.3)
                    sign = -1.0 if side == 0 else 1.0
                    spawn[ep * r + robot] = (sign * half_l, y)
                    goal[ep * r + robot] = (-sign * half_l, y + rng.uniform(-0.3, 0.3))
        layout = _robot_block(n, r - 1)
        num_static = num_dyn = 0
        legs = np.zeros((n, 0, 2))
        group = torch.arange(n) // r
        yaw0 = np.arctan2(*(goal - spawn)[:, ::-1].T)
    else:
        out, params = _generated(name, e, seed)
        layout, spawn, goal = out[0], out[1].numpy().astype(np.float64), out[2].numpy().astype(np.float64)
        num_dyn = int(layout.dynamic[0].sum())
        num_static = layout.max_obstacles - num_dyn
        pos = layout.center_xy_m[:, num_static:].numpy().astype(np.float64)
        if name in ("scasparse", "scadense"):
            legs = _sca_legs(pos, spawn, goal)
        elif name == "hold":
            legs = 2.0 * spawn[:, None] - pos
        elif name == "dymaze":
            radius = np.where(layout.kind[:, num_static:].numpy() == BOX,
                              np.hypot(*layout.half_extent_m[:, num_static:].numpy().transpose(2, 0, 1)),
                              layout.half_extent_m[:, num_static:, 0].numpy())
            legs = _corridor_legs(layout, pos, radius, float(params.get("cell_m", 1.75)), rng)
        else:
            legs = pos.copy()
        group = torch.arange(e)
        yaw0 = rng.uniform(-math.pi, math.pi, size=e)
    n = layout.num_worlds
    spawn_t = torch.as_tensor(spawn, dtype=torch.float32)
    layout = layout.select(torch.arange(n))  # a copy we may move
    layout.center_xy_m -= spawn_t[:, None, :]
    f32 = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
    start = layout.center_xy_m[:, num_static:num_static + num_dyn].clone()
    goal_w = f32(goal) - spawn_t
    ends = torch.stack([torch.zeros_like(goal_w), goal_w], dim=1)
    return SceneBatch(name, layout, num_static, num_dyn, layout.max_obstacles - num_static - num_dyn, goal_w,
                      spawn_t, start, f32(legs) - spawn_t[:, None, :] if legs.size else start.clone(), f32(yaw0),
                      group, ends, mesh)


# -- helpers ---------------------------------------------------------------------------------------------
def rotate_xy(xy: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    c, s = torch.cos(yaw), torch.sin(yaw)
    return torch.stack([c * xy[:, 0] - s * xy[:, 1], s * xy[:, 0] + c * xy[:, 1]], dim=1)


def goal_command(goal_b: torch.Tensor, cfg: ScenarioCfg) -> torch.Tensor:
    """(N, 3) the goal-direction command from the goal in the yaw frame (N, 2): v_xy = unit(goal) x
    min(goal_speed, |goal| x 1/s) with v_x >= -goal_backward_m_s and |v_y| <= goal_lateral_m_s (the loco limits
    it tracks well), w_z = clamp(goal_yaw_gain x bearing, +-goal_max_yaw_rate) beyond 0.5 m."""
    d = goal_b.norm(dim=1)
    speed = d.clamp(max=cfg.goal_speed_m_s)
    bearing = torch.atan2(goal_b[:, 1], goal_b[:, 0])
    vx = (speed * torch.cos(bearing)).clamp(min=-cfg.goal_backward_m_s)
    vy = (speed * torch.sin(bearing)).clamp(-cfg.goal_lateral_m_s, cfg.goal_lateral_m_s)
    wz = (cfg.goal_yaw_gain * bearing).clamp(-cfg.goal_max_yaw_rate_rad_s, cfg.goal_max_yaw_rate_rad_s) * (d > 0.5)
    return torch.stack([vx, vy, wz], dim=1)
