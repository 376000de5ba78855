"""Navigation task: goal (x, y) + 180 rays -> a velocity command, run through the frozen shield (paper Sec. III-C).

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

import math
from dataclasses import dataclass, field, replace

import torch
from tensordict import TensorDict

from reasan.errors import ReasanError
from reasan.interface import LOCO_COMMAND_LIMITS, NUM_RAYS
from reasan.raycast.fan import LAYER_HEIGHTS_M, fan_angles_rad
from reasan.raycast.fan_torch import cast_fan_single_origin
from reasan.robots.go2 import go2
from reasan.scene.layouts import BOX, DYNAMIC_HEIGHT_M, DYNAMIC_SHAPES, ObstacleLayout
from reasan.scene.motion import MotionCfg, PingPong
from reasan.scene.layouts import take_rows
from reasan.tasks import rewards as R
from reasan.tasks.commands import uniform
from reasan.tasks.env import BatchedEnv
from reasan.tasks.nav_scenes import NavSceneCfg, maze_bank, scatter_bank
from reasan.tasks.ray_task import FIDELITIES, RaySensing, RayTaskCfg, check_loco_model, make_body
from reasan.tasks.shielded_body import ShieldedBody, check_shield_model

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
    hold_prob: float = 0.0
    """Scatter episodes whose goal is the spawn itself, the Hold scenario: the robot is to stay while the ping-pong
    obstacles cross where it stands (the shield dodges, the nav brings it back without walking into them)."""
    ring_radius_m: tuple[float, float] = (2.0, 3.0)
    """Ping-pong ring radius U(a, b + ring_radius_per_level_m * level) around the spawn."""
    ring_radius_per_level_m: float = 0.5
    fixed_level: int = -1
    """>= 0 holds every env at this level (evaluation)."""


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
    expert_obs: bool = False
    """Add the privileged observation group "expert" (reasan.experts.nav_expert) for a distillation teacher."""
    expert_path_points: int = 12
    """Points of the guidance path ahead in the "expert" group (at least 2)."""


def check_cfg(cfg: NavEnvCfg) -> None:
    if cfg.fidelity not in FIDELITIES:
        raise ReasanError(f"env.fidelity={cfg.fidelity!r}; valid: {', '.join(FIDELITIES)}")
    check_shield_model(cfg.shield_model, "the nav task's frozen shield")  # before the scene banks take seconds
    check_loco_model(cfg, "the nav task's frozen loco")
    if cfg.scene.scatter_guidance_subcells < 1 or cfg.scene.scatter_guidance_subcells % 2 == 0:
        raise ReasanError(f"env.scene.scatter_guidance_subcells={cfg.scene.scatter_guidance_subcells}; use an odd number")
    if not 0.0 <= cfg.curriculum.hold_prob <= 1.0:
        raise ReasanError(f"env.curriculum.hold_prob={cfg.curriculum.hold_prob}; it is a probability, in [0, 1]")
    if cfg.expert_obs and cfg.expert_path_points < 2:
        raise ReasanError(f"env.expert_path_points={cfg.expert_path_points}; the expert's path needs at least 2")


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
        near = layout.footprint_gaps(pos[:, :2]).topk(k, dim=1, largest=False).indices
        near_layout = layout.take(near)
        vel_w = torch.zeros_like(layout.center_xy_m)
        vel_w[:, self.dynamic_slots] = self.motion.velocity_xy[rows]
        hits = cast_fan_single_origin(pos, yaw, near_layout.kind, near_layout.center_xy_m, near_layout.half_extent_m,
                                      near_layout.yaw_rad, near_layout.height_m, take_rows(vel_w, near))
        layer = hits.distance_m.clamp(max=cfg.critic_ray_clip_m)  # (k, 3, R)
        nearest_m, best = layer.min(dim=1, keepdim=True)  # on CPU ~10x faster than argmin over dim 1
        hit = torch.gather(hits.obstacle_id, 1, best).squeeze(1).long()  # index into `near`, -1 = miss
        slot = torch.gather(near, 1, hit.clamp(min=0))
        vel = torch.gather(hits.obstacle_vel_xy, 1, best[..., None].expand(-1, -1, -1, 2)).squeeze(1)
        c, s = torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]
        self.layer_dist_m[rows] = layer
        self.ray_dist_m[rows] = nearest_m.squeeze(1).clamp(max=cfg.ray_clip_m)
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
    def _reset_envs(self, env_ids: torch.Tensor) -> dict[str, float | torch.Tensor]:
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
        self.guidance_on.index_fill_(0, env_ids, True)
        hold = None
        if cur.hold_prob > 0.0:  # drawn only then, so that runs without Hold episodes keep their random stream
            hold = (torch.rand(k, generator=self.generator, device=dev) < cur.hold_prob) & (
                self.env_type[env_ids] == SCATTER)
            self.goal_w[env_ids] = torch.where(hold[:, None], torch.zeros_like(self.goal_w[env_ids]), self.goal_w[env_ids])
            self.guidance_on[env_ids] = ~hold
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
        self.motion.reset(env_ids, torch.zeros(k, 2, device=dev), active, through=hold)  # unit ring, scaled below
        high = cur.ring_radius_m[1] + cur.ring_radius_per_level_m * level.float()
        radius = cur.ring_radius_m[0] + (high[:, None] - cur.ring_radius_m[0]) * torch.rand(
            k, nd, generator=self.generator, device=dev)
        for buf in (self.motion.pos, self.motion.start, self.motion.target):
            buf[env_ids] = buf[env_ids] * radius[..., None]
        lay.center_xy_m[rows, slots] = self.motion.pos[env_ids]
        self.body.reset(env_ids, self._rand(-math.pi, math.pi, (k,)))
        self.body.write_obstacles(env_ids, self._pool_layout(env_ids))  # after the reset (it restores mocap poses)
        for buf in (self.actions, self.prev_actions, self.prev_prev_actions):
            buf.index_fill_(0, env_ids, 0.0)
        start = self.goal_w[env_ids].norm(dim=1)  # the robot stands at the origin
        self.start_dist[env_ids] = start
        self.dist[env_ids] = start
        self.prev_dist[env_ids] = start
        self._sense(env_ids)
        self.guide_w[env_ids] = self.guidance_at(env_ids, self.body.base_pos_w[env_ids, :2])
        log["/curriculum/mean_dynamic_obstacles"] = active.float().mean()  # 0-d: read with the iteration's other logs
        return log

    def _pool_layout(self, env_ids: torch.Tensor) -> ObstacleLayout:
        """What the body's obstacle pool gets: in physics the nearest num_pool_static static obstacles within
        physics_static_radius_m of the spawn (origin), then the dynamic block; otherwise the whole layout."""
        lay = self.layout.select(env_ids)
        if self.num_pool_static == self.num_static:
            return lay
        static = lay.take(torch.arange(self.num_static, device=self.device).expand(len(env_ids), -1))
        gaps = static.footprint_gaps(torch.zeros(len(env_ids), 2, device=self.device))
        order = gaps.topk(self.num_pool_static, dim=1, largest=False)
        near = static.take(order.indices)
        near.kind[order.values > self.cfg.scene.physics_static_radius_m] = -1
        dyn = lay.take(self.dynamic_slots.expand(len(env_ids), -1))
        return ObstacleLayout.cat_slots([near, dyn])

    def _update_levels(self, env_ids: torch.Tensor) -> dict[str, float | torch.Tensor]:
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
        # 0-d tensors, read with the iteration's other logs: no host sync per reset
        reached = ((d < cur.promote_within_m) & started).float().sum() / started.float().sum().clamp(min=1.0)
        return {"/curriculum/mean_level": self.levels.float().mean(), "/nav/reached_goal": reached}

    def set_goals(self, goal_xy_w: torch.Tensor, world_ids: torch.Tensor | None = None) -> TensorDict:
        """Give these worlds (default all) hand-set goals (k, 2), world frame (evaluation). Their guidance is
        switched off (zero) for the rest of the episode; returns the refreshed observations."""
        ids = torch.arange(self.num_envs, device=self.device) if world_ids is None else \
            torch.as_tensor(world_ids, dtype=torch.long, device=self.device).reshape(-1)
        self.goal_w[ids] = torch.as_tensor(goal_xy_w, dtype=torch.float32, device=self.device).reshape(-1, 2)
        self.guidance_on.index_fill_(0, ids, False)
        d = (self.goal_w[ids] - self.body.base_pos_w[ids, :2]).norm(dim=1)
        self.start_dist[ids], self.dist[ids], self.prev_dist[ids] = d, d, d
        self.guide_w.index_fill_(0, ids, 0.0)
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
        groups = {"proprio": self.proprio_obs(), "rays": rays, "priv": priv, "critic_rays": critic_rays}
        if cfg.expert_obs:
            from reasan.experts.nav_expert import nav_expert_observation

            groups["expert"] = nav_expert_observation(self)
        return TensorDict(groups, batch_size=[n], device=self.device)

    def state_dict(self) -> dict:
        return {"levels": self.levels.cpu()}

    def load_state_dict(self, state: dict) -> None:
        levels = state.get("levels")
        if levels is not None and levels.shape == self.levels.shape:
            self.levels.copy_(levels.to(self.levels))
