"""Navigation task: goal (x, y) + 180 rays -> a velocity command, run through the frozen shield (facts section 4).

One env step: nav action (3, raw) -> ShieldedBody: the frozen safety shield (its own LSTM per world, fed the
same noisy rays the nav policy sees) -> the inner Body: the frozen loco policy in MuJoCo ("physics") or the
fitted planar response ("kinematic"), which clamps the command to the loco limits.

Scene: the first half of the worlds are Scatter (partial pillar walls on a 1.25 m grid, reasan.scene.layouts.
scatter, plus up to 9 ping-pong obstacles by curriculum level), the second half Maze (40 x 40 perfect mazes of
1.75 m cells, no moving obstacles). Static layouts, their (spawn, goal) pairs and the Dijkstra guidance of each
pair come from seeded banks built once; each reset draws one pair. Bodies stand robots at their world origin,
so each world's layout, goal and guidance grid are shifted by -spawn.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from reasan.errors import ReasanError
from reasan.paths import resolve_model_path
from reasan.policies.frozen import LOCO_COMMAND_LIMITS, load_frozen
from reasan.interface import NUM_RAYS
from reasan.raycast.fan import LAYER_HEIGHTS_M, fan_angles_rad
from reasan.raycast.fan_torch import cast_fan_single_origin
from reasan.robots.go2 import go2
from reasan.scene import maze as mz
from reasan.scene.guidance import BatchedGuidance, occupancy_grid
from reasan.scene.layouts import (BOX, DYNAMIC_HEIGHT_M, DYNAMIC_SHAPES, ObstacleLayout, _grid_cells, maze_layout,
                                  maze_origin_xy, scatter)
from reasan.scene.motion import MotionCfg, PingPong
from reasan.tasks import rewards as R
from reasan.tasks.bodies import Body, Contacts, loco_policy_path
from reasan.tasks.commands import uniform
from reasan.tasks.env import BatchedEnv
from reasan.tasks.ray_task import FIDELITIES, RaySensing, RayTaskCfg, make_body
from reasan.tasks.shield import PROPRIO_DIM as SHIELD_PROPRIO_DIM

PROPRIO_DIM = 11
PRIV_DIM = 5
SCATTER, MAZE = 0, 1


# -- configs ------------------------------------------------------------------------------------------


@dataclass
class NavRewardWeights:
    """Facts section 4 (each term x 0.02 s, sum not clipped)."""

    close_to_goal_1: float = 40.0
    close_to_goal_2: float = 15.0
    close_to_goal_3: float = 5.0
    stop_at_goal: float = -2.0
    stay_at_goal: float = 5.0
    forward_vel: float = 0.5
    backward_vel: float = -4.0
    progress: float = 20.0
    follow_guide: float = 1.0
    not_follow_guide: float = -5.0
    bad_control: float = -0.5
    time_spent: float = -5.0
    action_rate: float = -0.01
    action_smoothness: float = -0.01
    cmd_limits: float = -10.0
    collision: float = -100.0
    termination: float = -100.0
    ttc: float = -0.5
    bad_vel: float = -2.0


@dataclass
class NavRewardCfg:
    """Thresholds of the reward terms."""

    goal_radii_m: tuple[float, float, float] = (0.5, 1.0, 2.0)
    """close_to_goal_1/2/3."""
    near_goal_m: float = 2.0
    """d < this: 'at the goal' (stop/stay terms on; forward/backward/guide/time terms off)."""
    heading_cos: float = 0.2
    """forward_vel: unit base-frame velocity v_x > this; backward_vel: < -this."""
    follow_cos: float = 0.7
    not_follow_cos: float = 0.1
    min_guide_norm: float = 0.1
    """Guidance vectors at most this long count as 'no guidance'."""


@dataclass
class NavCurriculumCfg:
    num_levels: int = 10
    promote_within_m: float = 2.0
    """Level + 1 when the episode ends within this distance of the goal."""
    demote_fraction: float = 0.5
    """Level - 1 when it ends farther than this fraction of the start distance (and was not promoted)."""
    max_dynamic: int = 9
    """Active ping-pong obstacles = level (Scatter only), at most this many."""
    no_dynamic_prob: float = 0.1
    ring_radius_m: tuple[float, float] = (2.0, 3.0)
    """Ping-pong ring radius U(a, b + ring_radius_per_level_m * level) around the spawn."""
    ring_radius_per_level_m: float = 0.5
    fixed_level: int = -1
    """>= 0 holds every env at this level (evaluation)."""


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
class NavEnvCfg(RayTaskCfg):
    shield_model: str = "models/shield"
    """The frozen shield: a model folder (policy.pt preferred), policy.pt, checkpoint or .onnx."""
    episode_length_s: float = 15.0
    undesired_force_limit_n: float = 1.0
    """Stricter than the shield's 5 N (the release's value)."""
    rewards: NavRewardWeights = field(default_factory=NavRewardWeights)
    reward_cfg: NavRewardCfg = field(default_factory=NavRewardCfg)
    curriculum: NavCurriculumCfg = field(default_factory=NavCurriculumCfg)
    scene: NavSceneCfg = field(default_factory=NavSceneCfg)
    motion: MotionCfg = field(default_factory=MotionCfg)


def missing_shield_check(shield_model) -> Path:
    """The shield model's resolved path; a one-line error naming how to get one when it is missing."""
    path = resolve_model_path(shield_model)
    if not path.exists():
        raise ReasanError(f"shield model {str(path)!r} not found; train one with reasan-train shield and export it "
                          f"(reasan-export RUN --out models/shield), or set env.shield_model")
    return path


def check_cfg(cfg: NavEnvCfg) -> None:
    missing_shield_check(cfg.shield_model)  # before the scene banks take seconds to build
    if cfg.fidelity not in FIDELITIES:
        raise ReasanError(f"env.fidelity={cfg.fidelity!r}; valid: {', '.join(FIDELITIES)}")
    if cfg.scene.scatter_guidance_subcells < 1 or cfg.scene.scatter_guidance_subcells % 2 == 0:
        raise ReasanError(f"env.scene.scatter_guidance_subcells={cfg.scene.scatter_guidance_subcells}; use an odd number")


# -- the shield in the loop -----------------------------------------------------------------------------


class ShieldLineageWarning(UserWarning):
    """The frozen shield was trained against another loco model than the one it drives here."""


def _onnx_metadata(path: Path) -> dict:
    from reasan.artifacts import onnx_metadata

    return onnx_metadata(path)


def _recorded_loco(shield: Path) -> dict | None:
    """{path, sha256, ...} of the loco model a shield records it was trained against, or None if it records none.

    An exported folder's policy.onnx (or export.json) carries a fingerprint taken at export time; a bare
    checkpoint or policy.pt only its env_cfg's loco_model path, fingerprinted as that path is now."""
    from reasan.artifacts import module_fingerprint

    folder = shield if shield.is_dir() else shield.parent
    candidates = [shield] if shield.suffix == ".onnx" else [folder / "policy.onnx", folder / "export.json"]
    for file in candidates:
        if not file.is_file():
            continue
        try:
            meta = _onnx_metadata(file) if file.suffix == ".onnx" else json.loads(file.read_text())
        except Exception:  # noqa: BLE001  a foreign file: fall through to the checkpoint
            continue
        rec = (meta.get("lower_modules") or {}).get("loco")
        if rec is not None:
            return rec
    try:
        from reasan.artifacts import model_metadata, resolve_model_file

        infos = model_metadata(resolve_model_file(loco_policy_path(shield), "policy", "torch"))
        path = (infos.get("env_cfg") or {}).get("loco_model")
    except Exception:  # noqa: BLE001
        return None
    return None if not path else module_fingerprint(resolve_model_path(path))


def shield_loco_mismatch(shield_model, loco_model) -> str | None:
    """A message naming both when the shield's metadata says it was trained against other loco weights than
    loco_model; None when they match or the shield records nothing to compare."""
    from reasan.artifacts import module_fingerprint, sha256_file

    shield, loco = resolve_model_path(shield_model), resolve_model_path(loco_model)
    rec = _recorded_loco(shield)
    if rec is None:
        return None
    ours = module_fingerprint(loco)
    folder = loco if loco.is_dir() else loco.parent
    shas = {ours.get("sha256")} | {sha256_file(folder / n) for n in ("policy.onnx", "policy.pt") if (folder / n).is_file()}
    shas.discard(None)
    if rec.get("sha256") is not None:
        if rec["sha256"] in shas:
            return None
        return (f"shield model {str(shield)!r} was trained against loco {rec.get('path')!r} (task {rec.get('task')}, "
                f"iteration {rec.get('iteration')}, sha256 {rec['sha256'][:12]}) but env.loco_model is {str(loco)!r} "
                f"(sha256 {str(ours.get('sha256'))[:12]}); the pair is untested")
    if rec.get("path") and resolve_model_path(rec["path"]).resolve() != loco.resolve():
        return (f"shield model {str(shield)!r} was trained against loco {rec['path']!r} (missing, cannot be verified) "
                f"but env.loco_model is {str(loco)!r}")
    return None


class ShieldedBody(Body):
    """The frozen shield over an inner Body: ``step(nav_command)`` feeds the shield [gyro x 0.25, gravity,
    nav command (raw), previous shield action] (noise-free) and the rays last given to ``set_rays`` (the nav
    policy's noisy actor rays), then walks the inner body under the shield's output (which the inner body
    clamps to the loco limits). ``shield_action`` (N, 3) is the last raw shield output.

    State tensors (base_pos_w, ...) are the inner body's; other attributes (pool, loco, ...) forward to it."""

    def __init__(self, inner: Body, shield_model, num_worlds: int, loco_model=None):
        self.inner = inner
        self.sim = inner.sim
        dev = inner.sim.device
        path = missing_shield_check(shield_model)
        self.shield = load_frozen(loco_policy_path(path), "shield", num_worlds, device=dev)
        self.shield.check_obs_dim(SHIELD_PROPRIO_DIM + NUM_RAYS, "the shield inside the nav task")
        if hasattr(self.shield, "check_finite"):
            self.shield.check_finite = False  # rays and proprio are finite by construction; skip the sync
        if loco_model is not None:
            message = shield_loco_mismatch(path, loco_model)
            if message:
                warnings.warn(message, ShieldLineageWarning, stacklevel=2)
        self.rays = torch.ones(num_worlds, NUM_RAYS, device=dev)
        self.nav_command = torch.zeros(num_worlds, 3, device=dev)
        self.shield_action = torch.zeros(num_worlds, 3, device=dev)

    def __getattr__(self, name):
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    base_pos_w = property(lambda self: self.inner.base_pos_w)
    base_yaw_rad = property(lambda self: self.inner.base_yaw_rad)
    base_lin_vel_b = property(lambda self: self.inner.base_lin_vel_b)
    base_ang_vel_b = property(lambda self: self.inner.base_ang_vel_b)
    projected_gravity = property(lambda self: self.inner.projected_gravity)

    def set_rays(self, rays: torch.Tensor) -> None:
        """The (N, 180) normalised rays the shield sees at the next step."""
        self.rays = rays

    def shield_proprio(self) -> torch.Tensor:
        """(N, 12) noise-free: gyro x 0.25, projected gravity, the nav command (raw), previous shield action."""
        return torch.cat([self.base_ang_vel_b * 0.25, self.projected_gravity, self.nav_command, self.shield_action], dim=1)

    def reset(self, world_ids, yaw_rad):
        self.inner.reset(world_ids, yaw_rad)
        self.shield.reset(world_ids)
        self.nav_command[world_ids] = 0.0
        self.shield_action[world_ids] = 0.0

    def step(self, command):
        self.nav_command.copy_(command)
        self.shield_action.copy_(self.shield.act(self.shield_proprio(), self.rays))
        return self.inner.step(self.shield_action)

    def write_obstacles(self, world_ids, layout):
        self.inner.write_obstacles(world_ids, layout)

    def move_obstacles(self, slots, center_xy_m, yaw_rad):
        self.inner.move_obstacles(slots, center_xy_m, yaw_rad)

    def contacts(self, layout) -> Contacts:
        return self.inner.contacts(layout)


# -- scene banks ----------------------------------------------------------------------------------------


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


# -- helpers --------------------------------------------------------------------------------------------


def obstacle_gaps(layout: ObstacleLayout, xy: torch.Tensor) -> torch.Tensor:
    """(N, K) distance, m, from points xy (N, 2) to each slot's footprint (negative inside; inf if unused)."""
    d = xy[:, None, :] - layout.center_xy_m
    c, s = torch.cos(layout.yaw_rad), torch.sin(layout.yaw_rad)
    hx, hy = layout.half_extent_m[..., 0], layout.half_extent_m[..., 1]
    qx = (c * d[..., 0] + s * d[..., 1]).abs() - hx
    qy = (-s * d[..., 0] + c * d[..., 1]).abs() - hy
    box = torch.hypot(qx.clamp(min=0), qy.clamp(min=0)) + torch.maximum(qx, qy).clamp(max=0)
    cyl = d.norm(dim=-1) - hx
    gap = torch.where(layout.kind == BOX, box, cyl)
    return torch.where(layout.active, gap, torch.full_like(gap, math.inf))


def _take(t: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """t (N, K, ...) rows idx (N, k) -> (N, k, ...)."""
    view = idx.view(*idx.shape, *([1] * (t.ndim - 2))).expand(*idx.shape, *t.shape[2:])
    return torch.gather(t, 1, view)


def take_slots(layout: ObstacleLayout, idx: torch.Tensor) -> ObstacleLayout:
    """The slots idx (N, k) of each world as a k-slot layout."""
    return ObstacleLayout(*(_take(getattr(layout, f), idx) for f in
                            ("kind", "center_xy_m", "half_extent_m", "yaw_rad", "height_m", "dynamic")))


def _rotate(xy: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """Rotate (N, 2) by yaw (N,) (body -> world for +yaw)."""
    c, s = torch.cos(yaw), torch.sin(yaw)
    return torch.stack([c * xy[:, 0] - s * xy[:, 1], s * xy[:, 0] + c * xy[:, 1]], dim=1)


def _unit(v: torch.Tensor) -> torch.Tensor:
    return v / v.norm(dim=-1, keepdim=True).clamp(min=1e-6)


# -- the env --------------------------------------------------------------------------------------------


class NavEnv(BatchedEnv, RaySensing):
    """Observation groups: proprio (11), rays (180, normalised, noisy), priv (5), critic_rays (540)."""

    def __init__(self, cfg: NavEnvCfg):
        check_cfg(cfg)
        n, sc = cfg.num_envs, cfg.scene
        bank_device = "cuda" if cfg.sim_device.startswith("cuda") and torch.cuda.is_available() else "cpu"
        banks = [scatter_bank(sc, cfg.seed, bank_device), maze_bank(sc, cfg.seed + 1)]
        num_static = max(b.layout.max_obstacles for b in banks)
        num_dyn = cfg.curriculum.max_dynamic
        self.num_pool_static = min(num_static, sc.physics_max_static) if cfg.fidelity == "physics" else num_static
        inner = make_body(cfg, self.num_pool_static + num_dyn)
        body = ShieldedBody(inner, cfg.shield_model, n, loco_model=cfg.loco_model)
        super().__init__(cfg, body.sim, go2.POLICY_DT_S, 3, cfg.seed)
        dev = self.device
        self.body: ShieldedBody = body
        self.banks = [b.padded(num_static).to(dev) for b in banks]
        self.num_static = num_static
        self.layout = ObstacleLayout.cat_slots([ObstacleLayout.empty(n, num_static),
                                                ObstacleLayout.empty(n, num_dyn, dynamic=True)]).to(dev)
        self.dynamic_slots = torch.arange(num_static, num_static + num_dyn, device=dev)
        self.pool_dynamic_slots = torch.arange(self.num_pool_static, self.num_pool_static + num_dyn, device=dev)
        self.motion = PingPong(n, num_dyn, replace(cfg.motion, start_radius_m=(1.0, 1.0)), self.generator, dev)
        n_scatter = min(n, int(math.ceil(n * sc.scatter_fraction)))
        self.env_type = torch.full((n,), MAZE, dtype=torch.long, device=dev)
        self.env_type[:n_scatter] = SCATTER
        self.type_ids = [torch.arange(0, n_scatter, device=dev), torch.arange(n_scatter, n, device=dev)]
        self.ray_dirs_b = torch.stack([torch.cos(fan_angles_rad()), torch.sin(fan_angles_rad())], dim=1).to(dev)
        self.limits = torch.tensor(LOCO_COMMAND_LIMITS, device=dev)
        self.actions = torch.zeros(n, 3, device=dev)
        self.prev_actions = torch.zeros_like(self.actions)
        self.prev_prev_actions = torch.zeros_like(self.actions)
        self.entry = torch.zeros(n, dtype=torch.long, device=dev)
        self.spawn_xy = torch.zeros(n, 2, device=dev)
        """Each world's spawn in its bank layout's frame (world frame = layout frame - spawn)."""
        self.goal_w = torch.zeros(n, 2, device=dev)
        self.guidance_on = torch.ones(n, dtype=torch.bool, device=dev)
        self.start_dist = torch.ones(n, device=dev)
        self.dist = torch.ones(n, device=dev)
        self.prev_dist = torch.ones(n, device=dev)
        self.guide_w = torch.zeros(n, 2, device=dev)
        self.levels = torch.zeros(n, dtype=torch.long, device=dev)
        self.num_dynamic = torch.zeros(n, dtype=torch.long, device=dev)
        self.layer_dist_m = torch.full((n, len(LAYER_HEIGHTS_M), NUM_RAYS), cfg.critic_ray_clip_m, device=dev)
        self.ray_dist_m = torch.full((n, NUM_RAYS), cfg.ray_clip_m, device=dev)
        self.ray_obstacle_vel_b = torch.zeros(n, NUM_RAYS, 2, device=dev)
        self.ray_hit_dynamic = torch.zeros(n, NUM_RAYS, dtype=torch.bool, device=dev)
        self.near_layout: ObstacleLayout | None = None
        self._died = torch.zeros(n, dtype=torch.bool, device=dev)
        self.reset()

    def _rand(self, low, high, shape) -> torch.Tensor:
        return uniform(low, high, shape, self.generator, self.device)

    # -- sensing -------------------------------------------------------------------------------------
    def _sense(self, ids: torch.Tensor | None = None) -> None:
        """Ray fan (1 origin x 3 layers) against each world's nearest obstacles; rows ids (default all, which
        also keeps the culled layout for the footprint contacts)."""
        body, cfg = self.body, self.cfg
        rows = slice(None) if ids is None else ids
        pos, yaw = body.base_pos_w[rows], body.base_yaw_rad[rows]
        layout = self.layout if ids is None else self.layout.select(ids)
        k = min(cfg.scene.nearest_for_rays, layout.max_obstacles)
        near = obstacle_gaps(layout, pos[:, :2]).topk(k, dim=1, largest=False).indices
        near_layout = take_slots(layout, near)
        vel_w = torch.zeros_like(layout.center_xy_m)
        vel_w[:, self.dynamic_slots] = self.motion.velocity_xy[rows]
        hits = cast_fan_single_origin(pos, yaw, near_layout.kind, near_layout.center_xy_m, near_layout.half_extent_m,
                                      near_layout.yaw_rad, near_layout.height_m, _take(vel_w, near))
        layer = hits.distance_m.clamp(max=cfg.critic_ray_clip_m)  # (k, 3, R)
        best = layer.argmin(dim=1, keepdim=True)
        hit = torch.gather(hits.obstacle_id, 1, best).squeeze(1).long()  # index into `near`, -1 = miss
        slot = torch.gather(near, 1, hit.clamp(min=0))
        vel = torch.gather(hits.obstacle_vel_xy, 1, best[..., None].expand(-1, -1, -1, 2)).squeeze(1)
        c, s = torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]
        self.layer_dist_m[rows] = layer
        self.ray_dist_m[rows] = layer.amin(dim=1).clamp(max=cfg.ray_clip_m)
        self.ray_hit_dynamic[rows] = (hit >= 0) & (slot >= self.num_static)
        self.ray_obstacle_vel_b[rows] = torch.stack([c * vel[..., 0] + s * vel[..., 1],
                                                     -s * vel[..., 0] + c * vel[..., 1]], dim=-1)
        if ids is None:
            self.near_layout = near_layout

    def guidance_at(self, world_ids: torch.Tensor, points_w: torch.Tensor) -> torch.Tensor:
        """World-frame unit guidance (k, 2) of worlds world_ids (k,) at world points (k, 2); zero where the goal
        is unreachable, outside the guidance grid, or for worlds whose goal was set by hand (set_goals)."""
        world_ids = torch.as_tensor(world_ids, dtype=torch.long, device=self.device).reshape(-1)
        points_w = torch.as_tensor(points_w, dtype=torch.float32, device=self.device).reshape(-1, 2)
        out = torch.zeros_like(points_w)
        for kind, bank in enumerate(self.banks):
            sel = (self.env_type[world_ids] == kind).nonzero(as_tuple=False).squeeze(-1)
            if sel.numel():
                w = world_ids[sel]
                out[sel] = bank.guidance.lookup(self.entry[w], points_w[sel] + self.spawn_xy[w])
        return out * self.guidance_on[world_ids, None]

    def _guidance_all(self) -> torch.Tensor:
        out = torch.zeros(self.num_envs, 2, device=self.device)
        for ids, bank in zip(self.type_ids, self.banks):
            if ids.numel():
                out[ids] = bank.guidance.lookup(self.entry[ids], self.body.base_pos_w[ids, :2] + self.spawn_xy[ids])
        return out * self.guidance_on[:, None]

    # -- step ----------------------------------------------------------------------------------------
    def _apply_actions(self, actions: torch.Tensor) -> torch.Tensor:
        self.prev_prev_actions.copy_(self.prev_actions)
        self.prev_actions.copy_(self.actions)
        self.actions.copy_(actions)
        self.motion.step(self.step_dt)
        self.layout.center_xy_m[:, self.dynamic_slots] = self.motion.pos
        self.body.move_obstacles(self.pool_dynamic_slots, self.motion.pos, self.layout.yaw_rad[:, self.dynamic_slots])
        return self.body.step(actions)

    def _update_state(self) -> None:
        self._sense()
        b, cfg = self.body, self.cfg
        self.vel_xy_b = b.base_lin_vel_b[:, :2]
        self.ttc_s = R.time_to_collision(self.ray_dist_m, self.ray_hit_dynamic, self.ray_obstacle_vel_b,
                                         self.ray_dirs_b, self.vel_xy_b, cfg.ttc_max_s)
        self.contact = b.contacts(self.near_layout)
        base_hit = self.contact.base_n > cfg.base_contact_threshold_n
        tipped = -b.projected_gravity[:, 2] < cfg.min_upright_gravity_z
        crashed = self.contact.undesired_max_n > cfg.undesired_force_limit_n
        self._died = base_hit | tipped | crashed
        self._died_reasons = {"base_contact": base_hit, "tilt": tipped, "collision": crashed}
        self.prev_dist = self.dist
        self.dist = (self.goal_w - b.base_pos_w[:, :2]).norm(dim=1)
        self.guide_w = self._guidance_all()

    def _reward_terms(self) -> dict[str, tuple[float, torch.Tensor]]:
        cfg, w, rc, b = self.cfg, self.cfg.rewards, self.cfg.reward_cfg, self.body
        d = self.dist
        near = d < rc.near_goal_m
        far = (~near).float()
        total_s = self.max_episode_length * self.step_dt
        t_left = (total_s - self.episode_length_buf.float() * self.step_dt).clamp(min=0.0)
        time_weight = (t_left / total_s).square()
        v_hat_b = _unit(self.vel_xy_b)
        u_w = _unit(_rotate(self.vel_xy_b, b.base_yaw_rad))
        guide = self.guide_w
        has_guide = guide.norm(dim=1) > rc.min_guide_norm
        align = (u_w * guide).sum(dim=1)
        timeout = self.episode_length_buf >= self.max_episode_length
        vel3 = torch.cat([self.vel_xy_b, b.base_ang_vel_b[:, 2:3]], dim=1)
        terms = {
            "close_to_goal_1": (w.close_to_goal_1, lambda: (d < rc.goal_radii_m[0]).float() * time_weight),
            "close_to_goal_2": (w.close_to_goal_2, lambda: (d < rc.goal_radii_m[1]).float() * time_weight),
            "close_to_goal_3": (w.close_to_goal_3, lambda: (d < rc.goal_radii_m[2]).float() * time_weight),
            "stop_at_goal": (w.stop_at_goal, lambda: self.vel_xy_b.square().sum(dim=1) * near.float()),
            "stay_at_goal": (w.stay_at_goal,
                             lambda: torch.exp(-4.0 * vel3.norm(dim=1)) * near.float() * torch.exp(-2.0 * d)),
            "forward_vel": (w.forward_vel, lambda: (v_hat_b[:, 0] > rc.heading_cos).float() * far),
            "backward_vel": (w.backward_vel, lambda: (v_hat_b[:, 0] < -rc.heading_cos).float() * far),
            "progress": (w.progress, lambda: (self.prev_dist - d).clamp(min=0.0)),
            "follow_guide": (w.follow_guide, lambda: torch.where(
                near | ~has_guide, torch.ones_like(d), (align > rc.follow_cos).float())),
            "not_follow_guide": (w.not_follow_guide,
                                 lambda: ((align < rc.not_follow_cos) & has_guide & ~near).float()),
            "bad_control": (w.bad_control,
                            lambda: 1.0 - torch.exp(-2.0 * (self.actions - b.shield_action).square().sum(dim=1))),
            "time_spent": (w.time_spent, lambda: torch.exp(-t_left) * far),
            "action_rate": (w.action_rate, lambda: R.action_rate_l2(self.actions, self.prev_actions)),
            "action_smoothness": (w.action_smoothness, lambda: R.action_smoothness_l2(
                self.actions, self.prev_actions, self.prev_prev_actions)),
            "cmd_limits": (w.cmd_limits, lambda: R.command_limits(self.actions, self.limits)),
            "collision": (w.collision, lambda: self.contact.undesired_count),
            "termination": (w.termination, lambda: ((self._died | timeout) & (d > rc.near_goal_m)).float()),
            "ttc": (w.ttc, lambda: torch.exp(-2.0 * self.ttc_s.amin(dim=1))),
            "bad_vel": (w.bad_vel, lambda: torch.exp(
                -2.0 * R.ttc_along(self.ttc_s, self.ray_dirs_b, self.vel_xy_b, cfg.ttc_temperature))),
        }
        return {name: (weight, fn()) for name, (weight, fn) in terms.items() if weight != 0.0}

    def _terminations(self):
        return self._died, self._died_reasons

    def _step_events(self) -> None:
        """Nothing between resets: goals hold for the episode."""

    # -- resets, curriculum --------------------------------------------------------------------------
    def _reset_envs(self, env_ids: torch.Tensor) -> dict[str, float]:
        sc, cur, dev = self.cfg.scene, self.cfg.curriculum, self.device
        k = int(env_ids.numel())
        log = self._update_levels(env_ids)
        lay = self.layout
        ns, nd = self.num_static, int(self.dynamic_slots.numel())
        for kind, bank in enumerate(self.banks):
            ids = env_ids[self.env_type[env_ids] == kind]
            m = int(ids.numel())
            if m == 0:
                continue
            entry = torch.randint(0, bank.num_pairs, (m,), generator=self.generator, device=dev)
            spawn = bank.spawn_xy[entry]
            tile = bank.layout.select(bank.pair_layout[entry])
            lay.kind[ids, :ns] = tile.kind
            lay.center_xy_m[ids, :ns] = tile.center_xy_m - spawn[:, None, :]
            lay.half_extent_m[ids, :ns] = tile.half_extent_m
            lay.yaw_rad[ids, :ns] = tile.yaw_rad
            lay.height_m[ids, :ns] = tile.height_m
            self.entry[ids] = entry
            self.spawn_xy[ids] = spawn
            self.goal_w[ids] = bank.goal_xy[entry] - spawn + self._rand(-sc.goal_jitter_m, sc.goal_jitter_m, (m, 2))
        self.guidance_on[env_ids] = True
        # ping-pong obstacles by level (Scatter only), on a ring U(2, 3 + 0.5 level) around the spawn
        level = self.levels[env_ids]
        active = level.clamp(max=nd)
        none = torch.rand(k, generator=self.generator, device=dev) < cur.no_dynamic_prob
        active = torch.where(none | (self.env_type[env_ids] != SCATTER), torch.zeros_like(active), active)
        self.num_dynamic[env_ids] = active
        on = torch.arange(nd, device=dev)[None, :] < active[:, None]
        shape = torch.randint(0, len(DYNAMIC_SHAPES), (k, nd), generator=self.generator, device=dev)
        if sc.dynamic_shape >= 0:
            shape.fill_(sc.dynamic_shape)
        table = torch.tensor(DYNAMIC_SHAPES, device=dev)
        kinds, halves = table[shape, 0].to(torch.int8), table[shape, 1]
        rows, slots = env_ids[:, None], self.dynamic_slots[None, :]
        lay.kind[rows, slots] = torch.where(on, kinds, torch.full_like(kinds, -1))
        lay.half_extent_m[rows, slots] = halves[..., None].expand(-1, -1, 2)
        lay.height_m[rows, slots] = DYNAMIC_HEIGHT_M
        lay.yaw_rad[rows, slots] = self._rand(-math.pi, math.pi, (k, nd)) * (kinds == BOX)
        self.motion.reset(env_ids, torch.zeros(k, 2, device=dev), active)  # unit ring, scaled below
        high = cur.ring_radius_m[1] + cur.ring_radius_per_level_m * level.float()
        radius = cur.ring_radius_m[0] + (high[:, None] - cur.ring_radius_m[0]) * torch.rand(
            k, nd, generator=self.generator, device=dev)
        for buf in (self.motion.pos, self.motion.start, self.motion.target):
            buf[env_ids] = buf[env_ids] * radius[..., None]
        lay.center_xy_m[rows, slots] = self.motion.pos[env_ids]
        self.body.reset(env_ids, self._rand(-math.pi, math.pi, (k,)))
        self.body.write_obstacles(env_ids, self._pool_layout(env_ids))  # after the reset (it restores mocap poses)
        for buf in (self.actions, self.prev_actions, self.prev_prev_actions):
            buf[env_ids] = 0.0
        start = self.goal_w[env_ids].norm(dim=1)  # the robot stands at the origin
        self.start_dist[env_ids] = start
        self.dist[env_ids] = start
        self.prev_dist[env_ids] = start
        self._sense(env_ids)
        self.guide_w[env_ids] = self.guidance_at(env_ids, self.body.base_pos_w[env_ids, :2])
        log["/curriculum/mean_dynamic_obstacles"] = float(active.float().mean())
        return log

    def _pool_layout(self, env_ids: torch.Tensor) -> ObstacleLayout:
        """What the body's obstacle pool gets: in physics the nearest num_pool_static static obstacles within
        physics_static_radius_m of the spawn (origin), then the dynamic block; otherwise the whole layout."""
        lay = self.layout.select(env_ids)
        if self.num_pool_static == self.num_static:
            return lay
        static = take_slots(lay, torch.arange(self.num_static, device=self.device).expand(len(env_ids), -1))
        gaps = obstacle_gaps(static, torch.zeros(len(env_ids), 2, device=self.device))
        order = gaps.topk(self.num_pool_static, dim=1, largest=False)
        near = take_slots(static, order.indices)
        near.kind[order.values > self.cfg.scene.physics_static_radius_m] = -1
        dyn = take_slots(lay, self.dynamic_slots.expand(len(env_ids), -1))
        return ObstacleLayout.cat_slots([near, dyn])

    def _update_levels(self, env_ids: torch.Tensor) -> dict[str, float]:
        cur = self.cfg.curriculum
        started = self.episode_length_buf[env_ids] > 0  # the very first reset is not an episode end
        d, start = self.dist[env_ids], self.start_dist[env_ids]
        up = (d < cur.promote_within_m) & started
        down = (d > cur.demote_fraction * start) & started & ~up
        level = self.levels[env_ids] + up.long() - down.long()
        random_level = torch.randint(0, cur.num_levels, level.shape, generator=self.generator, device=self.device)
        self.levels[env_ids] = torch.where(level >= cur.num_levels, random_level, level.clamp(min=0))
        if cur.fixed_level >= 0:
            self.levels[env_ids] = cur.fixed_level
        log = {"/curriculum/mean_level": float(self.levels.float().mean())}
        if bool(started.any()):
            log["/nav/reached_goal"] = float((d < cur.promote_within_m)[started].float().mean())
        return log

    def set_goals(self, goal_xy_w: torch.Tensor, world_ids: torch.Tensor | None = None) -> TensorDict:
        """Give these worlds (default all) hand-set goals (k, 2), world frame (evaluation). Their guidance is
        switched off (zero) for the rest of the episode; returns the refreshed observations."""
        ids = torch.arange(self.num_envs, device=self.device) if world_ids is None else \
            torch.as_tensor(world_ids, dtype=torch.long, device=self.device).reshape(-1)
        self.goal_w[ids] = torch.as_tensor(goal_xy_w, dtype=torch.float32, device=self.device).reshape(-1, 2)
        self.guidance_on[ids] = False
        d = (self.goal_w[ids] - self.body.base_pos_w[ids, :2]).norm(dim=1)
        self.start_dist[ids], self.dist[ids], self.prev_dist[ids] = d, d, d
        self.guide_w[ids] = 0.0
        self._obs = self._observations()
        return self._obs

    # -- observations --------------------------------------------------------------------------------
    def goal_b(self) -> torch.Tensor:
        """(N, 2) goal (x, y) in the yaw-only base frame, m."""
        rel = self.goal_w - self.body.base_pos_w[:, :2]
        return _rotate(rel, -self.body.base_yaw_rad)

    def proprio_obs(self, noise: bool = True) -> torch.Tensor:
        """(N, 11): gyro x 0.25, projected gravity, goal in the yaw frame (m), previous nav action (raw)."""
        return torch.cat([self.gyro_gravity_obs(noise), self.goal_b(), self.actions], dim=1)

    def _observations(self) -> TensorDict:
        n, cfg = self.num_envs, self.cfg
        rays = self.ray_obs()
        self.body.set_rays(rays)  # the shield sees the same noisy rays at the next step
        priv = torch.cat([self.body.base_lin_vel_b, self.guide_w], dim=1)
        critic_rays = (self.layer_dist_m / cfg.critic_ray_clip_m).reshape(n, -1)
        return TensorDict({"proprio": self.proprio_obs(), "rays": rays, "priv": priv, "critic_rays": critic_rays},
                          batch_size=[n], device=self.device)

    def state_dict(self) -> dict:
        return {"levels": self.levels.cpu()}

    def load_state_dict(self, state: dict) -> None:
        levels = state.get("levels")
        if levels is not None and levels.shape == self.levels.shape:
            self.levels.copy_(levels.to(self.levels))
