"""Navigation evaluation scenarios of ``reasan-play`` (paper Tables I and II, and the multi-robot test) in CPU MuJoCo.

Scenarios (scenes from reasan/cfg/scenes/*.toml, one parallel world per episode):

- scasparse, scadense: scattered static obstacles (large / small spacing) + 3 dynamic ones; goal 10-15 m away;
  15 s. Each dynamic obstacle shuttles across the straight start-goal line (to its mirror image through the
  line, a leg of at least 3 m).
- maze: a 40 x 40 perfect maze, goal 3-12 cells of path away; 30 s; no dynamic obstacles.
- dymaze: a 20 x 20 maze + 4 dynamic obstacles that shuttle along straight corridor runs (up to 3 cells,
  never through a wall), blocking passages; 30 s.
- hold: no static obstacles; 2-4 obstacles shuttle through the start (random bearings) while the robot holds
  its start (goal = start); success = no termination during the episode (15 s, our choice: the paper does not
  give one).
- multirobot: R robots (default 2) in free space traverse between two ends 8 m apart (half start at each end,
  so they meet head-on); on reaching its goal a robot turns to the other end. Each robot lives in its own
  world and sees the others as moving box obstacles (0.7 x 0.4 x 0.5 m, at their current poses) through its
  own rays (and collides with them in physics); 30 s.
- mesh: a scene from a mesh file (reasan.scene.mesh_scene; default the shipped office), each episode one of its
  routes; 40 s. MuJoCo collides with its convex pieces, the rays see them through a BVH (reasan.eval.scene_rays).

Systems (``--modules``): REASAN (nav -> shield -> loco), expert (map) (the map expert of reasan.experts.nav_expert
on the scene's ground-truth guidance in place of nav; expert (map, no shield) drives loco directly), REA (the
shield with the goal-direction command as its input), pass-through (the goal-direction command straight to loco), End2End (needs a model; this version has
no task that trains one). The goal-direction command (``goal_command``): straight towards the goal at
min(1.5 m/s, |goal| x 1/s) (|v_y| <= 1 m/s, v_x >= -1 m/s), turning to face it at 1.5 x bearing (at most
1.5 rad/s) beyond 0.5 m.

Machinery reused: the physics Body of the shield / nav tasks (reasan.tasks.bodies.PhysicsBody: the frozen loco
policy in MuJoCo with domain randomisation, pushes off; ShieldedBody: the frozen shield over it, fed the rays
the nav policy sees), the nav task's ray fan (1 origin x 3 layers, min, clip 3 m, / 3, noise-free) and its
termination rule (base contact > 1 N, tilt (-g_z < 0.75), an undesired body pressing > 1 N). Only the scene,
the goals and the obstacle motion are the scenario's. With ``rays="estimator"`` the shield and nav see the
exteroceptive estimator's rays from simulated Mid-360 grids (reasan.raycast.mid360.Mid360) + IMU, 15-frame
histories as reasan.deploy.pipeline feeds them. ``onnx=True`` runs one ONNX Pipeline per world instead of the
batched torch policies (policy.pt).

Outcomes per episode: success = within ``goal_radius_m`` (1.0 m, as the release's goal controller) of the goal before the
episode time; termination = the nav rule above (collision or fall); timeout otherwise. Worlds stop counting at
their outcome. A collision *event* is an undesired body starting to touch (> 0.1 N); collisions per minute count
them over the counted time. Sim failures ("unstable") are left out of every rate and counted.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from reasan.errors import ReasanError
from reasan.eval.batched_estimator import BatchedEstimator
from reasan.eval.metrics import episode_metrics, summarize_finite_seeds
from reasan.progress import bar, sim_bar
from reasan.eval.scene_batch import SceneBatch, goal_command, rotate_xy, scene_batch
from reasan.eval.scene_rays import SceneRays
from reasan.eval.systems import NON_LEARNED_SHIELD, ScenarioCfg, System, check_cfg, check_systems
from reasan.experts.nav_expert import MapExpertNav
from reasan.interface import NUM_RAYS
from reasan.robots.go2 import go2
from reasan.scene.layouts import ObstacleLayout
from reasan.scene.mesh_scene import MeshScene
from reasan.scene.motion import MotionCfg, PingPong

REACTION_RANGE_M = 3.0
"""multirobot: a reaction counts when another robot is this close (the rays' range)."""


@dataclass
class Trace:
    """World 0 of a run, one row per step: the state the step started from (time, base xy and yaw, the goal,
    the dynamic/robot slot poses, clearance, whether the world still counted) and what the step did (the input
    command: nav output or goal-direction command; what reached loco: shield output or the input; the rays the
    policies saw)."""

    layout: ObstacleLayout
    """World 0 at the start (static obstacles; the moving slots' poses are in moving_xy / moving_yaw)."""
    num_static: int
    mesh: MeshScene | None = None
    """mesh: the scene in world 0's frame."""
    t: list = field(default_factory=list)
    xy: list = field(default_factory=list)
    yaw: list = field(default_factory=list)
    command: list = field(default_factory=list)
    output: list = field(default_factory=list)
    rays: list = field(default_factory=list)
    goal: list = field(default_factory=list)
    moving_xy: list = field(default_factory=list)
    moving_yaw: list = field(default_factory=list)
    clearance: list = field(default_factory=list)
    active: list = field(default_factory=list)
    outcome: str = ""
    scenario: str = ""
    system: str = ""

    def arrays(self) -> dict[str, np.ndarray]:
        keys = ("t", "xy", "yaw", "command", "output", "rays", "goal", "moving_xy", "moving_yaw", "clearance", "active")
        return {k: np.asarray(getattr(self, k)) for k in keys}


# -- the worlds ------------------------------------------------------------------------------------------
class ScenarioWorlds:
    """All worlds of one (scenario, system, seed): the physics body, the scene, the policies; ``run()``."""

    def __init__(self, cfg: ScenarioCfg, system: System, seed: int, scene: SceneBatch | None = None):
        from reasan.tasks.bodies import PhysicsBody

        self.cfg, self.system, self.seed = cfg, system, seed
        self.scene = scene if scene is not None else scene_batch(cfg, seed)
        sc = self.scene
        n = self.num_envs = sc.num_worlds
        self.layout = sc.layout
        self.num_pool_static = min(sc.num_static, cfg.pool_static)
        moving = sc.num_dynamic + sc.num_robot_slots
        self.moving_slots = torch.arange(sc.num_static, sc.num_static + moving)
        self.pool_moving_slots = torch.arange(self.num_pool_static, self.num_pool_static + moving)
        self.inner = PhysicsBody(n, max(self.num_pool_static + moving, 1), system.loco, seed, "cpu", "cpu",
                                 cfg.num_threads, cfg.domain_rand, mesh_scene=sc.mesh)
        self.sensing = SceneRays(cfg, sc)
        self.sim = self.inner.sim
        self.step_dt = go2.POLICY_DT_S
        self.body = self.inner
        self.pipelines = self.nav = self.estimator = None
        check_systems(cfg, [system])
        if cfg.onnx:
            self.pipelines = [self._pipeline() for _ in range(n)]
        else:
            if system.shield is not None or system.label in NON_LEARNED_SHIELD:
                from reasan.tasks.shielded_body import ShieldedBody

                shield = system.shield
                if system.label in NON_LEARNED_SHIELD:
                    from reasan.experts.ray_cbf import RayCbfShield
                    from reasan.experts.ray_predictive import RayPredictiveShield

                    filters = {"cbf": RayCbfShield, "predictive": RayPredictiveShield}
                    shield = filters[NON_LEARNED_SHIELD[system.label]].for_loco(n, system.loco)
                self.body = ShieldedBody(self.inner, shield, n, loco_model=system.loco)
            if system.top == "nav":
                self.nav = self._load_nav(system.nav, n)
            elif system.top == "expert":
                self.nav = MapExpertNav(self)
            if cfg.rays == "estimator" and system.estimator is not None:
                self.estimator = BatchedEstimator(system.estimator, n)
        self.lidar = None
        if cfg.rays == "estimator" and system.estimator is not None:
            from reasan.raycast.mid360 import Mid360

            self.lidar = Mid360(n, torch.Generator().manual_seed(seed + 104_729))
        self.generator = torch.Generator().manual_seed(seed)
        self.motion = PingPong(n, sc.num_dynamic, MotionCfg(speed_range_m_s=tuple(cfg.obstacle_speed_m_s)),
                               self.generator)
        self.goal_w = sc.goal_w.clone()
        self.prev_nav = torch.zeros(n, 3)
        self.command = torch.zeros(n, 3)
        self.output = torch.zeros(n, 3)
        self.rays = torch.ones(n, NUM_RAYS)
        self.clearance = torch.full((n,), math.inf)
        self._reset()

    # -- construction ------------------------------------------------------------------------------------
    @staticmethod
    def _load_nav(path: Path, n: int):
        from reasan.policies.frozen import load_frozen
        from reasan.tasks.bodies import loco_policy_path

        policy = load_frozen(loco_policy_path(path), "nav", n, slot="the scenarios' nav slot")
        if hasattr(policy, "check_finite"):
            policy.check_finite = False
        return policy

    def _pipeline(self):
        from reasan.deploy.estimator import estimator_onnx
        from reasan.artifacts import POLICY_FILE
        from reasan.deploy.pipeline import Pipeline

        def onnx(path: Path | None, in_folder) -> Path | None:
            """``path`` itself, or for a folder the file ``in_folder(folder)`` picks."""
            if path is None:
                return None
            path = Path(path)
            out = in_folder(path) if path.is_dir() else path
            if out.suffix != ".onnx":
                raise ReasanError(f"--onnx needs ONNX files; {str(path)!r} is not one (export it with reasan-export)")
            return out

        s = self.system
        policy = lambda folder: folder / POLICY_FILE  # noqa: E731
        est = onnx(s.estimator, estimator_onnx) if self.cfg.rays == "estimator" else None
        return Pipeline(loco=onnx(s.loco, policy), shield=onnx(s.shield, policy),
                        nav=onnx(s.nav, policy) if s.top == "nav" else None, estimator=est)

    def _reset(self) -> None:
        n, sc = self.num_envs, self.scene
        ids = torch.arange(n)
        self.body.reset(ids, sc.yaw0)
        if sc.num_dynamic:
            self.motion.pos[:] = sc.leg_start
            self.motion.start[:] = sc.leg_start
            self.motion.target[:] = sc.leg_target
            lo, hi = self.cfg.obstacle_speed_m_s
            self.motion.speed[:] = lo + (hi - lo) * torch.rand(n, sc.num_dynamic, generator=self.generator)
            self.layout.center_xy_m[:, sc.num_static:sc.num_static + sc.num_dynamic] = self.motion.pos
        self._place_robots()
        self._write_pool()
        if sc.mesh is not None:
            from reasan.scene.mesh_mujoco import place_mesh_scene

            place_mesh_scene(self.sim, sc.offset_xy)
        for p in (self.nav, self.estimator):
            if p is not None:
                p.reset()
        if self.pipelines is not None:
            for p in self.pipelines:
                p.reset()
        self._sense()

    # -- obstacles ---------------------------------------------------------------------------------------
    def _place_robots(self) -> None:
        """multirobot: each world's robot slots take the other robots of its episode (their current poses)."""
        sc = self.scene
        if not sc.num_robot_slots:
            return
        xy = self.inner.base_pos_w[:, :2].cpu() + sc.offset_xy  # scene frame
        yaw = self.inner.base_yaw_rad.cpu()
        slots = torch.arange(sc.num_static + sc.num_dynamic, self.layout.max_obstacles)
        for w in range(self.num_envs):
            others = self.other_robots(w)
            self.layout.center_xy_m[w, slots] = xy[others] - sc.offset_xy[w]
            self.layout.yaw_rad[w, slots] = yaw[others]

    def other_robots(self, world: int) -> list[int]:
        """multirobot: the worlds of the other robots of this world's episode, in its robot slots' order."""
        first = int(self.scene.group[world]) * self.cfg.robots
        return [first + j for j in range(self.cfg.robots) if first + j != world]

    def _pool_layout(self) -> ObstacleLayout:
        lay, sc = self.layout, self.scene
        moving = lay.take(self.moving_slots.expand(self.num_envs, -1))
        if self.num_pool_static == sc.num_static:
            static = lay.take(torch.arange(sc.num_static).expand(self.num_envs, -1))
        else:
            static_all = lay.take(torch.arange(sc.num_static).expand(self.num_envs, -1))
            gaps = static_all.footprint_gaps(self.inner.base_pos_w[:, :2].cpu())
            order = gaps.topk(self.num_pool_static, dim=1, largest=False)
            static = static_all.take(order.indices)
            static.kind[order.values > self.cfg.pool_radius_m] = -1
        return ObstacleLayout.cat_slots([static, moving])

    def _write_pool(self) -> None:
        self.inner.write_obstacles(torch.arange(self.num_envs), self._pool_layout())

    def _move_obstacles(self, robots: bool) -> None:
        """Advance the dynamic obstacles one step (robots=False, before physics, as the nav task does) or give
        the robot slots the other robots' new poses (robots=True, after physics); mirror them into MuJoCo."""
        sc = self.scene
        if robots:
            if not sc.num_robot_slots:
                return
            self._place_robots()
        elif sc.num_dynamic:
            self.motion.step(self.step_dt)
            self.layout.center_xy_m[:, sc.num_static:sc.num_static + sc.num_dynamic] = self.motion.pos
        else:
            return
        self.inner.move_obstacles(self.pool_moving_slots, self.layout.center_xy_m[:, self.moving_slots],
                                  self.layout.yaw_rad[:, self.moving_slots])

    # -- sensing -----------------------------------------------------------------------------------------
    def _sense(self) -> None:
        """GT rays (1 origin x 3 layers, min, clip 3 m, / 3, noise-free) against each world's nearest obstacles
        and its static BVH (reasan.eval.scene_rays), clearance (base origin to the nearest footprint or mesh
        surface), and the estimator's rays where it runs."""
        b, lay = self.inner, self.layout
        pos, yaw = b.base_pos_w.cpu(), b.base_yaw_rad.cpu()
        gaps = lay.footprint_gaps(pos[:, :2])
        self.gt_rays = self.sensing.fan(lay, pos, yaw, gaps)
        self.clearance = self.sensing.clearance(pos, gaps)
        self.nearest_slot = gaps.argmin(dim=1)
        self.grid = None
        if self.lidar is not None:
            self.grid = self.sensing.lidar(self.lidar, lay, pos, b.loco.base_quat_w.cpu())
        if self.estimator is not None:
            self.rays = self.estimator(self.grid, b.projected_gravity, b.base_ang_vel_b)
        else:
            self.rays = self.gt_rays

    # -- one step ----------------------------------------------------------------------------------------
    def goal_b(self) -> torch.Tensor:
        b = self.inner
        return rotate_xy(self.goal_w - b.base_pos_w[:, :2].cpu(), -b.base_yaw_rad.cpu())

    @torch.inference_mode()
    def step(self, active: torch.Tensor) -> torch.Tensor:
        """Advance every world one 50 Hz step (inactive worlds get a zero command); the unstable mask (N,)."""
        goal_b = self.goal_b()
        self._move_obstacles(robots=False)
        unstable = self._step_onnx(goal_b, active) if self.pipelines is not None else self._step_torch(goal_b, active)
        self._move_obstacles(robots=True)
        return unstable

    def _step_torch(self, goal_b: torch.Tensor, active: torch.Tensor) -> torch.Tensor:
        b = self.inner
        self.rays_used = self.rays
        if self.nav is not None:
            proprio = torch.cat([b.base_ang_vel_b.cpu() * 0.25, b.projected_gravity.cpu(), goal_b, self.prev_nav], dim=1)
            command = self.nav.act(proprio, self.rays).float().cpu()
            self.prev_nav = command.clone()
        else:
            command = goal_command(goal_b, self.cfg)
        command = torch.where(active[:, None], command, torch.zeros_like(command))
        if self.body is not self.inner:
            self.body.set_rays(self.rays)
            unstable = self.body.step(command)
            self.output = self.body.shield_action.cpu().clone()
        else:
            unstable = self.inner.step(command)
            self.output = command.clone()
        self.command = command
        return unstable.cpu()

    def _step_onnx(self, goal_b: torch.Tensor, active: torch.Tensor) -> torch.Tensor:
        from reasan.deploy.pipeline import Sensors
        from reasan.policies.frozen import clamp_loco_command

        b = self.inner
        loco = b.loco
        goal_cmd = goal_command(goal_b, self.cfg)
        actions, commands, outputs, rays = [], [], [], []
        gyro, grav = loco.base_ang_vel_b.cpu().numpy(), loco.projected_gravity.cpu().numpy()
        q, qd = loco.joint_pos.cpu().numpy(), loco.joint_vel.cpu().numpy()
        for i, pipe in enumerate(self.pipelines):
            on = bool(active[i])
            s = Sensors(gyro=gyro[i], gravity=grav[i], joint_pos=q[i], joint_vel=qd[i],
                        rays=self.gt_rays[i].numpy() if pipe.estimator is None else None,
                        lidar_grid=self.grid[i].numpy() if pipe.estimator is not None else None,
                        goal=goal_b[i].numpy() if on else np.zeros(2, np.float32),
                        command=goal_cmd[i].numpy() * on)
            out = pipe.tick(s)
            actions.append(out.loco_action)
            cmd = out.nav_command if out.nav_command is not None else s.command
            commands.append(np.asarray(cmd, np.float32))
            outputs.append(out.shield_command if out.shield_command is not None else np.asarray(cmd, np.float32))
            rays.append(out.rays if out.rays is not None else self.gt_rays[i].numpy())
        loco.commands.copy_(clamp_loco_command(torch.as_tensor(np.stack(outputs), dtype=torch.float32)).to(loco.commands))
        unstable = loco.drive(torch.as_tensor(np.stack(actions), dtype=torch.float32).to(self.sim.device))
        b._refresh()
        self.command = torch.as_tensor(np.stack(commands))
        self.output = torch.as_tensor(np.stack(outputs), dtype=torch.float32)
        self.rays_used = torch.as_tensor(np.stack(rays), dtype=torch.float32)
        return unstable.cpu()

    # -- the episode -------------------------------------------------------------------------------------
    def run(self, frame_callback: Callable | None = None, trace: bool = True, stop_early: bool = True,
            on_step: Callable[[float], object] | None = None) -> dict:
        """Run the episode time; per-world results (tensors / lists) and the world-0 trace. ``on_step(dt)`` runs
        after every step (a progress bar)."""
        cfg, sc, n = self.cfg, self.scene, self.num_envs
        steps = int(round(cfg.duration_s / self.step_dt))
        refresh = max(int(round(cfg.pool_refresh_s / self.step_dt)), 1)
        active = torch.ones(n, dtype=torch.bool)
        outcome = ["timeout"] * n
        reason = [""] * n
        terminated, unstable_w = torch.zeros(n, dtype=torch.bool), torch.zeros(n, dtype=torch.bool)
        counted = torch.zeros(n, dtype=torch.long)
        collisions = torch.zeros(n, dtype=torch.long)
        robot_collisions = torch.zeros(n, dtype=torch.long)
        touching = torch.zeros(n, dtype=torch.bool)
        min_clear = torch.full((n,), math.inf)
        first_goal_s = torch.full((n,), math.nan)
        traversals = torch.zeros(n, dtype=torch.long)
        reacting = torch.zeros(n, dtype=torch.bool)
        reaction_m: list[list[float]] = [[] for _ in range(n)]
        min_robot_m = torch.full((n,), math.inf)
        multi = sc.num_robot_slots > 0
        tr = Trace(self.layout.select([0]), sc.num_static, sc.mesh and sc.mesh.shifted(-sc.offset_xy[0].numpy()),
                   scenario=sc.name, system=self.system.label) if trace else None
        ran = 0
        for step in range(steps):
            row = self._state_row(step, bool(active[0])) if tr is not None else None
            unstable = self.step(active)
            if row is not None:
                self._record(tr, row)
            ran += 1
            if self.num_pool_static < sc.num_static and (step + 1) % refresh == 0:
                self._write_pool()
            self._sense()
            b = self.inner
            contact = b.contacts(self.layout)
            undesired = contact.undesired_count.cpu() > 0
            why = {"collision": contact.undesired_max_n.cpu() > cfg.termination_force_n,
                   "base_contact": contact.base_n.cpu() > cfg.base_contact_n,
                   "tilt": -b.projected_gravity[:, 2].cpu() < cfg.min_upright_gravity_z}
            died = why["collision"] | why["base_contact"] | why["tilt"]
            new_touch = active & undesired & ~touching
            collisions += new_touch.long()
            if multi:
                robot_hit = new_touch & (self.nearest_slot >= sc.num_static + sc.num_dynamic)
                robot_collisions += robot_hit.long()
                others = self.layout.center_xy_m[:, sc.num_static + sc.num_dynamic:]
                robot_d = (others - b.base_pos_w[:, None, :2].cpu()).norm(dim=-1).min(dim=1).values  # centre to centre
                min_robot_m = torch.where(active, torch.minimum(min_robot_m, robot_d), min_robot_m)
                dev = (self.output[:, :2] - self.command[:, :2]).norm(dim=1)
                start = active & (dev > cfg.reaction_threshold_m_s) & ~reacting & (robot_d < REACTION_RANGE_M)
                for w in start.nonzero().flatten().tolist():
                    reaction_m[w].append(float(robot_d[w]))
                reacting = dev > cfg.reaction_threshold_m_s
            touching = undesired
            counted += active.long()
            min_clear = torch.where(active, torch.minimum(min_clear, self.clearance), min_clear)
            dist = (self.goal_w - b.base_pos_w[:, :2].cpu()).norm(dim=1)
            reached = active & (dist < cfg.goal_radius_m) & ~died & ~unstable
            if sc.name == "hold":
                reached = torch.zeros_like(reached)
            t_now = (step + 1) * self.step_dt
            first_goal_s = torch.where(reached & first_goal_s.isnan(), torch.full_like(first_goal_s, t_now), first_goal_s)
            broke = active & unstable
            end = active & died & ~unstable
            for w in broke.nonzero().flatten().tolist():
                outcome[w] = "unstable"
            for w in end.nonzero().flatten().tolist():
                outcome[w] = "termination"
                reason[w] = next(k for k, flag in why.items() if flag[w])
            unstable_w |= broke
            terminated |= end
            if multi:
                traversals += reached.long()
                if bool(reached.any()):  # turn to the other end
                    at_b = (self.goal_w - sc.ends_w[:, 1]).norm(dim=1) < 1e-4
                    new_goal = torch.where(at_b[:, None], sc.ends_w[:, 0], sc.ends_w[:, 1])
                    self.goal_w = torch.where(reached[:, None], new_goal, self.goal_w)
                active &= ~(broke | end)
            else:
                for w in reached.nonzero().flatten().tolist():
                    outcome[w] = "success"
                active &= ~(broke | end | reached)
            if frame_callback is not None:
                frame_callback(self)
            if on_step is not None:
                on_step(self.step_dt)
            if stop_early and not bool(active.any()):
                break
        if sc.name == "hold" or multi:
            for w in range(n):
                if outcome[w] == "timeout":
                    outcome[w] = "success" if sc.name == "hold" or traversals[w] > 0 else "timeout"
        if tr is not None:
            tr.outcome = outcome[0]
        return {"outcome": outcome, "reason": reason, "counted_steps": counted, "collisions": collisions,
                "min_clearance_m": min_clear,
                "time_to_goal_s": first_goal_s, "traversals": traversals, "robot_collisions": robot_collisions,
                "reaction_m": reaction_m, "min_robot_m": min_robot_m, "steps": ran, "trace": tr}

    def _state_row(self, step: int, active: bool) -> dict:
        b = self.inner
        return {"t": step * self.step_dt, "xy": b.base_pos_w[0, :2].cpu().numpy().copy(),
                "yaw": float(b.base_yaw_rad[0]), "goal": self.goal_w[0].numpy().copy(),
                "moving_xy": self.layout.center_xy_m[0, self.moving_slots].numpy().copy(),
                "moving_yaw": self.layout.yaw_rad[0, self.moving_slots].numpy().copy(),
                "clearance": float(self.clearance[0]), "active": active}

    def _record(self, tr: Trace, row: dict) -> None:
        """One trace row: the state the step started from (row) and what the step did."""
        for key, value in row.items():
            getattr(tr, key).append(value)
        tr.command.append(self.command[0].numpy().copy())
        tr.output.append(self.output[0].numpy().copy())
        tr.rays.append(self.rays_used[0].numpy().copy())


def run_scenario(cfg: ScenarioCfg, systems: list[System], progress: Callable[[str], None] | None = None,
                 frame_callback: Callable | None = None, keep_trace: bool = True) -> dict:
    """{"config", "scenario", "systems": {label: {metric: {"mean", "std", "per_seed"}}}} (JSON-able), plus
    "traces" {label: Trace of world 0, first seed} (not JSON; pop it before dumping).

    ``frame_callback(worlds)`` runs on every step of the first system's first seed (which then runs the full
    episode time, so a video has a known length)."""
    check_cfg(cfg)
    if not systems:
        raise ReasanError("no system to run")
    check_systems(cfg, systems)
    config = json.loads(json.dumps({**asdict(cfg), "episode_s": cfg.duration_s}))
    config["systems"] = {s.label: {k: (str(v) if v is not None else None) for k, v in asdict(s).items()
                                   if k not in ("label",)} for s in systems}
    result = {"config": config, "scenario": cfg.scenario, "systems": {}, "traces": {}}
    multi = cfg.scenario == "multirobot"
    with bar(len(systems) * len(cfg.seeds), cfg.scenario, unit="run") as runs:
        for i, system in enumerate(systems):
            per_seed = []
            for j, seed in enumerate(cfg.seeds):
                if progress is not None:
                    progress(f"{cfg.scenario} / {system.label} / seed {seed}")
                worlds = ScenarioWorlds(cfg, system, seed)
                callback = frame_callback if i == 0 and j == 0 else None
                with sim_bar(cfg.duration_s, f"{system.label} / seed {seed}") as sim:
                    r = worlds.run(frame_callback=callback, trace=keep_trace and j == 0, stop_early=callback is None,
                                   on_step=sim.update)
                runs.update()
                per_seed.append(episode_metrics(r, worlds.step_dt, multi))
                if j == 0 and r["trace"] is not None:
                    result["traces"][system.label] = r["trace"]
            result["systems"][system.label] = summarize_finite_seeds(per_seed)
    return result
