"""Safety-shield task: 180 rays + any velocity command -> a safe velocity command (paper Sec. III-B).

The shield's 3-d output drives the robot through a Body (reasan.tasks.bodies): the frozen loco policy in
MuJoCo ("physics") or the fitted planar response ("kinematic"); rewards, rays, commands and curricula are
the same in both. Scene: a SoftChase tile of composite static boxes per world (one of a seeded bank, redrawn
at each reset) plus up to 3 SoftChase obstacles by curriculum level (stage 2).

Variants (paper Table I): "rea" (the shield), "stat" (stage 1 only: static obstacles), "heu" (rewarded for
tracking a heuristic avoidance velocity instead of the command, without the time-to-collision terms).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
from tensordict import TensorDict

from reasan.errors import ReasanError
from reasan.interface import LOCO_COMMAND_LIMITS, NUM_RAYS
from reasan.raycast.fan import LAYER_HEIGHTS_M, fan_angles_rad
from reasan.raycast.fan_torch import cast_fan_single_origin
from reasan.robots.go2 import go2
from reasan.scene.layouts import DYNAMIC_HEIGHT_M, DYNAMIC_SHAPES, ObstacleLayout, maze_tiles, softchase_static
from reasan.scene.motion import MotionCfg, SoftChase
from reasan.scene.layouts import take_rows
from reasan.tasks import rewards as R
from reasan.tasks.bodies import Body
from reasan.tasks.commands import uniform
from reasan.tasks.env import BatchedEnv
from reasan.tasks.ray_task import FIDELITIES, RaySensing, RayTaskCfg, check_loco_model, make_body, response_lag_s

VARIANTS = ("rea", "stat", "heu")
PROPRIO_DIM = 12
PRIV_DIM = 6


@dataclass
class ShieldCommandCfg:
    """Input commands to be made safe: three random types (each drawn with probability 1/3) and, in stage 2,
    "returning" commands toward the episode's start point for the first returning_fraction of the envs."""

    type_ranges: tuple = ((1.5, 1.2, 3.0), (2.5, 0.5, 0.5), (0.5, 2.0, 0.5))
    """Per type, uniform +- range of (v_x m/s, v_y m/s, w_z rad/s)."""
    type_keep_prob: tuple = ((0.8, 0.5, 0.5), (0.9, 0.5, 0.5), (0.5, 0.9, 0.5))
    type_resample_s: tuple = ((2.0, 5.0), (4.0, 4.0), (4.0, 4.0))
    zero_xy_prob: float = 0.05
    zero_xy_prob_free: float = 0.2
    """In obstacle-free episodes."""
    returning_fraction: float = 1.0 / 3.0
    returning_speed_m_s: tuple[float, float] = (0.5, 2.0)
    returning_resample_s: tuple[float, float] = (5.0, 10.0)
    returning_zero_offset_prob: float = 0.1
    returning_pi_offset_prob: float = 0.1
    returning_stop_radius_m: float = 0.5
    returning_max_yaw_rate_rad_s: float = 3.0


@dataclass
class ShieldRewardWeights:
    track_lin_vel: float = 4.0
    track_ang_vel: float = 3.0
    action_rate: float = -0.01
    action_smoothness: float = -0.01
    cmd_limits: float = -10.0
    collision: float = -100.0
    bad_vel_move: float = -5.0
    bad_vel_still: float = -5.0
    bad_vel: float = -1.0


@dataclass
class ShieldCurriculumCfg:
    num_levels: int = 10
    dynamic_per_level: float = 0.4
    """Active SoftChase obstacles = floor(dynamic_per_level * level), at most max_dynamic (stage 2 only)."""
    max_dynamic: int = 3
    demote_below_s: float = 10.0
    """Level - 1 when an episode ends earlier than this; + 1 when it survives to the timeout."""
    no_obstacle_prob: float = 0.1
    """Share of random-command episodes without any obstacle."""
    fixed_level: int = -1
    """>= 0 holds every env at this level (evaluation, data collection: 9)."""
    random_start: bool = False
    """Start every env at a uniformly drawn level instead of 0 (imitation: the expert needs no curriculum)."""


@dataclass
class ShieldSceneCfg:
    bank_size: int = 512
    """Distinct static tiles (seeded); each reset draws one."""
    max_static: int = 100
    nearest_for_rays: int = 32
    """Rays are cast against each world's this-many nearest obstacles (all within 6 m in practice)."""
    static_obstacles: bool = True
    """False: no static tile (open ground with only the moving obstacles)."""
    maze_fraction: float = 0.0
    """Share of the bank that is small mazes (reasan.scene.layouts.maze_tiles: long walls, corridors, corners)
    instead of SoftChase tiles; 0 is the paper's scene."""
    dynamic_shape: int = -1
    """>= 0 gives every moving obstacle this DYNAMIC_SHAPES entry (0 = cylinder r 0.2, 1 = cylinder r 0.3, ...)."""


@dataclass
class ShieldEnvCfg(RayTaskCfg):
    variant: str = "rea"
    stage: int = 1
    """1: static obstacles only; 2: + SoftChase obstacles by level and returning commands."""
    commands: ShieldCommandCfg = field(default_factory=ShieldCommandCfg)
    rewards: ShieldRewardWeights = field(default_factory=ShieldRewardWeights)
    curriculum: ShieldCurriculumCfg = field(default_factory=ShieldCurriculumCfg)
    scene: ShieldSceneCfg = field(default_factory=ShieldSceneCfg)
    motion: MotionCfg = field(default_factory=MotionCfg)
    expert_obs: bool = False
    """Add the privileged observation groups "expert" and "expert_rays" (reasan.experts.teacher) for a distillation
    teacher."""
    expert_obstacles: int = 16
    """Nearest obstacles in the "expert" group."""


def shield_stage2_cfg() -> ShieldEnvCfg:
    return ShieldEnvCfg(stage=2)


def static_bank(cfg: ShieldSceneCfg, seed: int) -> ObstacleLayout:
    """The bank of static tiles: SoftChase tiles, the last maze_fraction of them small mazes."""
    mazes = int(round(cfg.maze_fraction * cfg.bank_size))
    tiles = softchase_static(cfg.bank_size - mazes, seed, max_static=cfg.max_static)
    if not mazes:
        return tiles
    return ObstacleLayout.cat_worlds([tiles, maze_tiles(mazes, seed + 1, max_static=cfg.max_static)])


def check_cfg(cfg: ShieldEnvCfg) -> None:
    if cfg.fidelity not in FIDELITIES:
        raise ReasanError(f"env.fidelity={cfg.fidelity!r}; valid: {', '.join(FIDELITIES)}")
    if cfg.variant not in VARIANTS:
        raise ReasanError(f"env.variant={cfg.variant!r}; valid: {', '.join(VARIANTS)}")
    if cfg.stage not in (1, 2):
        raise ReasanError(f"env.stage={cfg.stage}; valid: 1, 2")
    if not 0.0 <= cfg.scene.maze_fraction <= 1.0:
        raise ReasanError(f"env.scene.maze_fraction={cfg.scene.maze_fraction} must be within [0, 1]")
    if cfg.variant == "stat" and cfg.stage != 1:
        raise ReasanError("the stat variant trains stage 1 only; use env.stage=1")
    check_loco_model(cfg, "the shield task's frozen loco")


class ShieldEnv(BatchedEnv, RaySensing):
    """Observation groups: proprio (12), rays (180, normalised, noisy), priv (6), critic_rays (540 = 3 layers / 6 m)."""

    def __init__(self, cfg: ShieldEnvCfg):
        check_cfg(cfg)
        n = cfg.num_envs
        bank = static_bank(cfg.scene, cfg.seed)
        num_static, num_dyn = bank.max_obstacles, cfg.curriculum.max_dynamic
        body = make_body(cfg, num_static + num_dyn)
        super().__init__(cfg, body.sim, go2.POLICY_DT_S, 3, cfg.seed)
        dev = self.device
        self.body: Body = body
        self.bank = bank.to(dev)
        self.layout = ObstacleLayout.cat_slots([ObstacleLayout.empty(n, num_static),
                                                ObstacleLayout.empty(n, num_dyn, dynamic=True)]).to(dev)
        self.dynamic_slots = torch.arange(num_static, num_static + num_dyn, device=dev)
        self.motion = SoftChase(n, num_dyn, cfg.motion, self.generator, dev)
        self.ray_dirs_b = torch.stack([torch.cos(fan_angles_rad()), torch.sin(fan_angles_rad())], dim=1).to(dev)
        self.limits = torch.tensor(LOCO_COMMAND_LIMITS, device=dev)
        self.actions = torch.zeros(n, 3, device=dev)
        self.prev_actions = torch.zeros_like(self.actions)
        self.prev_prev_actions = torch.zeros_like(self.actions)
        self.commands = torch.zeros(n, 3, device=dev)
        self.command_time_left_s = torch.zeros(n, device=dev)
        self.returning = torch.zeros(n, dtype=torch.bool, device=dev)
        if cfg.stage == 2:
            self.returning[: int(n * cfg.commands.returning_fraction)] = True
        self.return_speed = torch.zeros(n, device=dev)
        self.return_offset = torch.zeros(n, device=dev)
        self.obstacle_free = torch.zeros(n, dtype=torch.bool, device=dev)
        self.levels = torch.zeros(n, dtype=torch.long, device=dev)
        if cfg.curriculum.random_start:
            self.levels = torch.randint(0, cfg.curriculum.num_levels, (n,), generator=self.generator, device=dev)
        self.layer_dist_m = torch.full((n, len(LAYER_HEIGHTS_M), NUM_RAYS), cfg.critic_ray_clip_m, device=dev)
        self.ray_dist_m = torch.full((n, NUM_RAYS), cfg.ray_clip_m, device=dev)
        self.ray_obstacle_vel_b = torch.zeros(n, NUM_RAYS, 2, device=dev)
        self.ray_hit_dynamic = torch.zeros(n, NUM_RAYS, dtype=torch.bool, device=dev)
        self.response_lag_s = response_lag_s(cfg, body).to(dev)
        """(N,) each robot's velocity time constant, s (the safety expert's lag)."""
        self.reset()

    def _rand(self, low, high, shape) -> torch.Tensor:
        return uniform(low, high, shape, self.generator, self.device)

    # -- sensing -------------------------------------------------------------------------------------
    def _cast(self, ids: torch.Tensor | None = None) -> None:
        """Ray fan (1 origin x 3 layers) against each world's nearest obstacles; rows ids (default all)."""
        body, cfg = self.body, self.cfg
        rows = slice(None) if ids is None else ids
        pos, yaw = body.base_pos_w[rows], body.base_yaw_rad[rows]
        layout = self.layout if ids is None else self.layout.select(ids)
        near = layout.nearest(pos[:, :2], cfg.scene.nearest_for_rays)
        vel_w = torch.zeros_like(layout.center_xy_m)
        vel_w[:, self.dynamic_slots] = self.motion.velocity_xy[rows]
        lay = layout.take(near)
        hits = cast_fan_single_origin(pos, yaw, lay.kind, lay.center_xy_m, lay.half_extent_m, lay.yaw_rad,
                                      lay.height_m, take_rows(vel_w, near))
        layer = hits.distance_m.clamp(max=cfg.critic_ray_clip_m)  # (k, 3, R)
        nearest_m, best = layer.min(dim=1, keepdim=True)  # on CPU ~10x faster than argmin over dim 1
        hit_slot = torch.gather(hits.obstacle_id, 1, best).squeeze(1).long()  # index into `near`, -1 = miss
        slot = torch.gather(near, 1, hit_slot.clamp(min=0))
        dynamic = (hit_slot >= 0) & (slot >= int(self.dynamic_slots[0]))
        vel = torch.gather(hits.obstacle_vel_xy, 1, best[..., None].expand(-1, -1, -1, 2)).squeeze(1)
        c, s = torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]
        vel_b = torch.stack([c * vel[..., 0] + s * vel[..., 1], -s * vel[..., 0] + c * vel[..., 1]], dim=-1)
        self.layer_dist_m[rows] = layer
        self.ray_dist_m[rows] = nearest_m.squeeze(1).clamp(max=cfg.ray_clip_m)
        self.ray_hit_dynamic[rows] = dynamic
        self.ray_obstacle_vel_b[rows] = vel_b

    # -- step ----------------------------------------------------------------------------------------
    def _apply_actions(self, actions: torch.Tensor) -> torch.Tensor:
        self.prev_prev_actions.copy_(self.prev_actions)
        self.prev_actions.copy_(self.actions)
        self.actions.copy_(actions)
        self.motion.step(self.body.base_pos_w[:, :2], self.step_dt)
        self.layout.center_xy_m[:, self.dynamic_slots] = self.motion.pos
        self.body.move_obstacles(self.dynamic_slots, self.motion.pos, self.layout.yaw_rad[:, self.dynamic_slots])
        return self.body.step(actions)

    def _update_state(self) -> None:
        self._cast()
        b, cfg = self.body, self.cfg
        self.vel_xy_b = b.base_lin_vel_b[:, :2]
        self.ttc_s = R.time_to_collision(self.ray_dist_m, self.ray_hit_dynamic, self.ray_obstacle_vel_b, self.ray_dirs_b,
                                         self.vel_xy_b, cfg.ttc_max_s)
        self.contact = b.contacts(self.layout)
        base_hit = self.contact.base_n > cfg.base_contact_threshold_n
        tipped = -b.projected_gravity[:, 2] < cfg.min_upright_gravity_z
        crashed = self.contact.undesired_max_n > cfg.undesired_force_limit_n
        self._died = base_hit | tipped | crashed
        self._died_reasons = {"base_contact": base_hit, "tilt": tipped, "collision": crashed}

    def tracking_target_xy(self) -> torch.Tensor:
        """(N, 2) the velocity the tracking reward asks for: the command, or for "heu" the heuristic one."""
        if self.cfg.variant == "heu":
            return R.heuristic_avoidance_velocity(self.commands[:, :2], self.ray_dist_m, self.ray_dirs_b)
        return self.commands[:, :2]

    def _reward_terms(self) -> dict[str, tuple[float, torch.Tensor]]:
        cfg, w, b = self.cfg, self.cfg.rewards, self.body
        cmd_xy = self.commands[:, :2]
        ttc_terms = cfg.variant != "heu"
        target = torch.cat([self.tracking_target_xy(), self.commands[:, 2:]], dim=1)
        terms = {
            "track_lin_vel": (w.track_lin_vel, lambda: R.track_lin_vel_xy_exp(target, b.base_lin_vel_b, 4.0)),
            "track_ang_vel": (w.track_ang_vel, lambda: R.track_ang_vel_z_exp(self.commands, b.base_ang_vel_b, 2.0)),
            "action_rate": (w.action_rate, lambda: R.action_rate_l2(self.actions, self.prev_actions)),
            "action_smoothness": (w.action_smoothness,
                                  lambda: R.action_smoothness_l2(self.actions, self.prev_actions, self.prev_prev_actions)),
            "cmd_limits": (w.cmd_limits, lambda: R.command_limits(self.actions, self.limits)),
            "collision": (w.collision, lambda: self.contact.undesired_count),
            "bad_vel_move": (w.bad_vel_move * ttc_terms, lambda: R.bad_vel_move(
                R.ttc_along(self.ttc_s, self.ray_dirs_b, cmd_xy, cfg.ttc_temperature), cmd_xy, self.vel_xy_b)),
            "bad_vel_still": (w.bad_vel_still * ttc_terms,
                              lambda: R.bad_vel_still(self.ttc_s.amin(dim=1), cmd_xy, self.vel_xy_b)),
            "bad_vel": (w.bad_vel * ttc_terms, lambda: torch.exp(
                -2.0 * R.ttc_along(self.ttc_s, self.ray_dirs_b, self.vel_xy_b, cfg.ttc_temperature))),
        }
        return {name: (weight, fn()) for name, (weight, fn) in terms.items() if weight != 0.0}

    def _terminations(self):
        return self._died, self._died_reasons

    # -- resets, curriculum, commands ----------------------------------------------------------------
    def _reset_envs(self, env_ids: torch.Tensor) -> dict[str, float | torch.Tensor]:
        cfg, cur, k = self.cfg, self.cfg.curriculum, int(env_ids.numel())
        log = self._update_levels(env_ids)
        # static tile from the bank; some random-command episodes run without any obstacle
        pick = torch.randint(0, self.bank.num_worlds, (k,), generator=self.generator, device=self.device)
        free = (torch.rand(k, generator=self.generator, device=self.device) < cur.no_obstacle_prob) & ~self.returning[env_ids]
        self.obstacle_free[env_ids] = free
        tile = self.bank.select(pick)
        ns = self.bank.max_obstacles
        lay = self.layout
        no_static = free[:, None] | (not cfg.scene.static_obstacles)
        lay.kind[env_ids, :ns] = torch.where(no_static, torch.full_like(tile.kind, -1), tile.kind)
        lay.center_xy_m[env_ids, :ns] = tile.center_xy_m
        lay.half_extent_m[env_ids, :ns] = tile.half_extent_m
        lay.yaw_rad[env_ids, :ns] = tile.yaw_rad
        lay.height_m[env_ids, :ns] = tile.height_m
        # SoftChase obstacles by level (stage 2), random shapes
        nd = int(self.dynamic_slots.numel())
        active = (cur.dynamic_per_level * self.levels[env_ids].float()).floor().long().clamp(max=nd) * (cfg.stage == 2)
        active = torch.where(free, torch.zeros_like(active), active)
        on = torch.arange(nd, device=self.device)[None, :] < active[:, None]
        shape = torch.randint(0, len(DYNAMIC_SHAPES), (k, nd), generator=self.generator, device=self.device)
        if cfg.scene.dynamic_shape >= 0:
            shape.fill_(cfg.scene.dynamic_shape)
        table = torch.tensor(DYNAMIC_SHAPES, device=self.device)
        kinds, halves = table[shape, 0].to(torch.int8), table[shape, 1]
        lay.kind[env_ids[:, None], self.dynamic_slots[None, :]] = torch.where(on, kinds, torch.full_like(kinds, -1))
        lay.half_extent_m[env_ids[:, None], self.dynamic_slots[None, :]] = halves[..., None].expand(-1, -1, 2)
        lay.height_m[env_ids[:, None], self.dynamic_slots[None, :]] = DYNAMIC_HEIGHT_M
        lay.yaw_rad[env_ids[:, None], self.dynamic_slots[None, :]] = self._rand(-math.pi, math.pi, (k, nd)) * (kinds == 1)
        origin = torch.zeros(k, 2, device=self.device)
        self.motion.reset(env_ids, origin)
        lay.center_xy_m[env_ids[:, None], self.dynamic_slots[None, :]] = self.motion.pos[env_ids]
        self.body.reset(env_ids, self._rand(-math.pi, math.pi, (k,)))
        self.body.write_obstacles(env_ids, lay.select(env_ids))  # after the reset, which restores the model's mocap poses
        for buf in (self.actions, self.prev_actions, self.prev_prev_actions):
            buf.index_fill_(0, env_ids, 0.0)
        self._resample_commands(env_ids)
        self._cast(env_ids)
        log["/curriculum/mean_dynamic_obstacles"] = active.float().mean()  # 0-d: read with the iteration's other logs
        return log

    def _update_levels(self, env_ids: torch.Tensor) -> dict[str, float | torch.Tensor]:
        cur = self.cfg.curriculum
        length = self.episode_length_buf[env_ids]
        survived = length >= self.max_episode_length
        short = length.float() * self.step_dt < cur.demote_below_s
        started = length > 0  # the very first reset is not an episode end
        level = self.levels[env_ids] + (survived & started).long() - (short & started).long()
        random_level = torch.randint(0, cur.num_levels, level.shape, generator=self.generator, device=self.device)
        self.levels[env_ids] = torch.where(level >= cur.num_levels, random_level, level.clamp(min=0))
        if cur.fixed_level >= 0:
            self.levels[env_ids] = cur.fixed_level
        return {"/curriculum/mean_level": self.levels.float().mean()}  # read with the iteration's other logs

    def _resample_commands(self, env_ids: torch.Tensor) -> None:
        c, k = self.cfg.commands, int(env_ids.numel())
        kind = torch.randint(0, 3, (k,), generator=self.generator, device=self.device)
        ranges = torch.tensor(c.type_ranges, device=self.device)[kind]
        keep = torch.rand(k, 3, generator=self.generator, device=self.device) < torch.tensor(c.type_keep_prob, device=self.device)[kind]
        cmd = (2.0 * torch.rand(k, 3, generator=self.generator, device=self.device) - 1.0) * ranges * keep
        zero_prob = torch.where(self.obstacle_free[env_ids], c.zero_xy_prob_free, c.zero_xy_prob)
        cmd[:, :2] *= (torch.rand(k, generator=self.generator, device=self.device) >= zero_prob)[:, None]
        bounds = torch.tensor(c.type_resample_s, device=self.device)[kind]
        self.commands[env_ids] = cmd
        self.command_time_left_s[env_ids] = bounds[:, 0] + (bounds[:, 1] - bounds[:, 0]) * torch.rand(
            k, generator=self.generator, device=self.device)
        ret = self.returning[env_ids]
        if bool(ret.any()):
            ids = env_ids[ret]
            m = int(ids.numel())
            self.return_speed[ids] = self._rand(*c.returning_speed_m_s, (m,))
            u = torch.rand(m, generator=self.generator, device=self.device)
            offset = self._rand(-math.pi, math.pi, (m,))
            offset = torch.where(u < c.returning_zero_offset_prob, torch.zeros_like(offset), offset)
            offset = torch.where((u >= c.returning_zero_offset_prob)
                                 & (u < c.returning_zero_offset_prob + c.returning_pi_offset_prob),
                                 torch.full_like(offset, math.pi), offset)
            self.return_offset[ids] = offset
            self.command_time_left_s[ids] = self._rand(*c.returning_resample_s, (m,))
            self._update_returning(ids)

    def _update_returning(self, ids: torch.Tensor) -> None:
        """Returning commands (recomputed each step): head back to the start point (the world origin)."""
        c = self.cfg.commands
        pos, yaw = self.body.base_pos_w[ids, :2], self.body.base_yaw_rad[ids]
        to_start = -pos
        dist = to_start.norm(dim=1)
        bearing = torch.atan2(to_start[:, 1], to_start[:, 0]) - yaw
        vx, vy = torch.cos(bearing), torch.sin(bearing)
        wz = (torch.remainder(bearing - self.return_offset[ids] + math.pi, 2 * math.pi) - math.pi).clamp(
            -c.returning_max_yaw_rate_rad_s, c.returning_max_yaw_rate_rad_s)
        cmd = torch.stack([vx * self.return_speed[ids], vy * self.return_speed[ids], wz], dim=1)
        self.commands[ids] = cmd * (dist >= c.returning_stop_radius_m)[:, None]

    def _step_events(self) -> None:
        self.command_time_left_s -= self.step_dt
        due = (self.command_time_left_s <= 0.0).nonzero(as_tuple=False).squeeze(-1)
        if due.numel() > 0:
            self._resample_commands(due)
        ret = self.returning.nonzero(as_tuple=False).squeeze(-1)
        if ret.numel() > 0:
            self._update_returning(ret)

    def set_commands(self, commands: torch.Tensor) -> TensorDict:
        """Hold these input commands (N, 3) from now on (evaluation); return the refreshed observations."""
        self.commands[:] = commands.to(self.device)
        self.command_time_left_s.fill_(float("inf"))
        self.returning.zero_()
        self._obs = self._observations()
        return self._obs

    # -- observations --------------------------------------------------------------------------------
    def proprio_obs(self, noise: bool = True) -> torch.Tensor:
        """(N, 12): gyro x 0.25, projected gravity, input command (raw), previous shield action (raw)."""
        return torch.cat([self.gyro_gravity_obs(noise), self.commands, self.actions], dim=1)

    def _observations(self) -> TensorDict:
        n, cfg = self.num_envs, self.cfg
        priv = torch.cat([self.body.base_lin_vel_b, torch.zeros(n, 3, device=self.device)], dim=1)
        critic_rays = (self.layer_dist_m / cfg.critic_ray_clip_m).reshape(n, -1)
        groups = {"proprio": self.proprio_obs(), "rays": self.ray_obs(), "priv": priv, "critic_rays": critic_rays}
        if cfg.expert_obs:
            from reasan.experts.teacher import CLEAN_RAYS_GROUP, EXPERT_GROUP

            groups[EXPERT_GROUP] = self.expert_observation()
            groups[CLEAN_RAYS_GROUP] = self.ray_obs(noise=False)
        return TensorDict(groups, batch_size=[n], device=self.device)

    def expert_observation(self) -> torch.Tensor:
        """(N, 7 + 7 x expert_obstacles) the safety expert's ground truth (reasan.experts.teacher.pack): input
        command, base velocity, each robot's response time constant, the nearest obstacles' constraints."""
        from reasan.experts import teacher
        from reasan.experts.safety import footprint_constraints

        lay, b = self.layout, self.body
        vel_w = torch.zeros_like(lay.center_xy_m)
        vel_w[:, self.dynamic_slots] = self.motion.velocity_xy
        cons = footprint_constraints(b.base_pos_w[:, :2], b.base_yaw_rad, lay.kind, lay.center_xy_m, lay.half_extent_m,
                                     lay.yaw_rad, vel_w, lay.dynamic, self.cfg.expert_obstacles)
        vel_b = torch.cat([b.base_lin_vel_b[:, :2], b.base_ang_vel_b[:, 2:3]], dim=1)
        return teacher.pack(self.commands, vel_b, self.response_lag_s, cons)

    def state_dict(self) -> dict:
        return {"levels": self.levels.cpu()}

    def load_state_dict(self, state: dict) -> None:
        levels = state.get("levels")
        if levels is not None and levels.shape == self.levels.shape:
            self.levels.copy_(levels)
