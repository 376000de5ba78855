"""Locomotion task: proprioception + velocity command -> 12 joint targets (paper Sec. III-A).

Goes beyond the release in one way: commands are omnidirectional, backward v_x included.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict

from reasan.geometry import quat_from_yaw, quat_rotate_inverse
from reasan.interface import LOCO_OBS_DIM, LOCO_OBS_LAYOUT
from reasan.robots.go2 import go2
from reasan.sim import BatchedSim, make_sim
from reasan.sim.actuator import joint_targets, smooth_action
from reasan.sim.batched import PdJoints
from reasan.tasks import rewards as R
from reasan.tasks.commands import next_range_fraction, sample_velocity_commands, scale_range, uniform
from reasan.tasks.env import BatchedEnv
from reasan.tasks.loco_cfg import LocoEnvCfg

CRITIC_EXTRA_LAYOUT = (
    ("base_lin_vel_b", 3, 2.0),
    ("foot_contact", 4, 1.0),
    ("applied_torque", 12, 1.0 / go2.TORQUE_LIMIT_NM),
    ("foot_lin_vel_w", 12, 1.0),
    ("foot_pos_rel_base_w", 12, 1.0),
)
"""Critic = noise-free actor obs + these (88 in all)."""
CRITIC_OBS_DIM = LOCO_OBS_DIM + sum(size for _, size, _ in CRITIC_EXTRA_LAYOUT)


def go2_pd_joints(model) -> PdJoints:
    return PdJoints(
        qpos_index=go2.joint_qpos_indices(model), dof_index=go2.joint_dof_indices(model),
        actuator_index=go2.actuator_indices(model), torque_limit_nm=go2.TORQUE_LIMIT_NM,
        velocity_limit_rad_s=go2.VELOCITY_LIMIT_RAD_S,
    )


class LocoEnv(BatchedEnv):
    """Go2 flat-ground velocity tracking with the release's rewards, randomisation and curriculum."""

    def __init__(self, cfg: LocoEnvCfg, sim: BatchedSim | None = None):
        model = go2.load_model()
        sim = sim or make_sim(model, cfg.num_envs, go2_pd_joints(model), backend=cfg.backend, device=cfg.sim_device,
                             num_threads=cfg.num_threads)
        super().__init__(cfg, sim, go2.POLICY_DT_S, go2.NUM_JOINTS, cfg.seed)
        n, dev = self.num_envs, self.device
        self._init_constants()
        self.actions = torch.zeros(n, go2.NUM_JOINTS, device=dev)
        self.prev_actions = torch.zeros_like(self.actions)
        self.commands = torch.zeros(n, 3, device=dev)
        self.command_time_left_s = torch.zeros(n, device=dev)
        self.push_time_left_s = torch.full((n,), cfg.domain_rand.push_interval_s, device=dev)
        self.air_time_s = torch.zeros(n, 4, device=dev)
        self.last_air_time_s = torch.zeros(n, 4, device=dev)
        self.peak_swing_height_m = torch.zeros(n, 4, device=dev)
        self.first_contact = torch.zeros(n, 4, dtype=torch.bool, device=dev)
        self.levels = torch.zeros(n, dtype=torch.long, device=dev)
        self.spawn_xy = torch.zeros(n, 2, device=dev)
        self.gait_terms_on = False
        cc = cfg.command_curriculum
        self.lin_range_fraction = cc.start_fraction if cc.enabled else 1.0
        self.yaw_range_fraction = cc.start_fraction if cc.enabled else 1.0
        self._curriculum_wait_s = cc.cooldown_s
        self._randomize_robots()
        self._refresh_kinematics()
        self.reset()

    def _init_constants(self) -> None:
        dev, sim, model = self.device, self.sim, self.sim.model
        self.default_joint_pos = torch.tensor(go2.DEFAULT_JOINT_POS_RAD, dtype=torch.float32, device=dev)
        self._gravity_dir_w = torch.tensor([0.0, 0.0, -1.0], device=dev).expand(self.num_envs, 3)
        self.action_scales = torch.tensor(go2.action_scales(), dtype=torch.float32, device=dev)
        self.soft_limits = torch.tensor(go2.soft_joint_limits_rad(model), dtype=torch.float32, device=dev)
        self._qpos_idx = torch.as_tensor(sim.joints.qpos_index, device=dev)
        self._dof_idx = torch.as_tensor(sim.joints.dof_index, device=dev)
        self._base_body = sim.body_index(go2.BASE_BODY)
        names = sim.contact_body_names
        self._base_contact = names.index(go2.BASE_BODY)
        self._foot_contact = torch.tensor([names.index(b) for b in go2.FOOT_BODIES], device=dev)
        self._foot_pos_cols = torch.cat([torch.arange(sim.sensor_slice(f"pos_{b}").start, sim.sensor_slice(f"pos_{b}").stop)
                                         for b in go2.FOOT_BODIES]).to(dev)
        self._foot_vel_cols = torch.cat([torch.arange(sim.sensor_slice(f"vel_{b}").start, sim.sensor_slice(f"vel_{b}").stop)
                                         for b in go2.FOOT_BODIES]).to(dev)
        self._robot_geoms = torch.tensor([g for g in range(model.ngeom) if model.geom_bodyid[g] != 0], device=dev)
        self._obs_scales = torch.tensor([s for _, size, s in LOCO_OBS_LAYOUT for _ in range(size)], device=dev)
        noise = self.cfg.noise
        per_term = {"base_ang_vel_b": noise.ang_vel, "projected_gravity": noise.gravity,
                    "joint_pos_minus_default": noise.joint_pos, "joint_vel": noise.joint_vel}
        self._obs_noise = torch.tensor([per_term.get(name, 0.0) for name, size, _ in LOCO_OBS_LAYOUT for _ in range(size)],
                                       device=dev) * float(noise.enabled)

    def _rand(self, low, high, shape) -> torch.Tensor:
        return uniform(low, high, shape, self.generator, self.device)

    def _randomize_robots(self) -> None:
        """Start-up randomisation of mass, CoM, friction and PD gains (one draw per world)."""
        dr, n, sim = self.cfg.domain_rand, self.num_envs, self.sim
        if not dr.enabled:
            sim.kp.fill_(go2.KP_NOMINAL)
            sim.kd.fill_(go2.KD_NOMINAL)
            return
        mass = sim.model_field("body_mass")
        inertia = sim.model_field("body_inertia")
        ipos = sim.model_field("body_ipos")
        b = self._base_body
        nominal = float(sim.model.body_mass[b])
        new_mass = nominal + self._rand(*dr.base_mass_offset_kg, (n,)).to(mass)
        inertia[:, b] = torch.from_numpy(sim.model.body_inertia[b]).to(inertia) * (new_mass / nominal)[:, None]
        mass[:, b] = new_mass
        com = torch.tensor(dr.base_com_offset_m, device=self.device)
        ipos[:, b] = torch.from_numpy(sim.model.body_ipos[b]).to(ipos) + (self._rand(-1.0, 1.0, (n, 3)) * com).to(ipos)
        friction = sim.model_field("geom_friction")
        friction[:, self._robot_geoms, 0] = self._rand(*dr.friction_range, (n, 1)).to(friction)
        sim.commit_model_fields()
        j = go2.NUM_JOINTS
        sim.kp.copy_(go2.KP_NOMINAL * self._rand(*dr.kp_scale_range, (n, j)))
        sim.kd.copy_(go2.KD_NOMINAL * self._rand(*dr.kd_scale_range, (n, j)))
        sim.motor_strength.copy_(self._rand(*dr.motor_strength_range, (n, j)))

    # -- step ----------------------------------------------------------------------------------------
    def _apply_actions(self, actions: torch.Tensor) -> torch.Tensor:
        self.prev_actions.copy_(self.actions)
        self.actions.copy_(actions)
        smoothed = smooth_action(self.actions, self.prev_actions, go2.ACTION_SMOOTHING)
        targets = joint_targets(smoothed, self.default_joint_pos, self.action_scales)
        return self.sim.step(targets, go2.DECIMATION, self.cfg.contact_history_substeps)

    def _update_state(self) -> None:
        self._refresh_kinematics()
        self._update_feet()
        self._died, self._died_reasons = self._compute_died()

    def _refresh_kinematics(self) -> None:
        """Frames, joint states, contacts and foot sensors from the sim (no timers advanced)."""
        sim = self.sim
        qpos, qvel = sim.qpos.float(), sim.qvel.float()
        self.base_pos_w = qpos[:, 0:3]
        self.base_quat_w = qpos[:, 3:7]
        self.base_lin_vel_b = quat_rotate_inverse(self.base_quat_w, qvel[:, 0:3])
        self.base_ang_vel_b = qvel[:, 3:6]
        self.projected_gravity = quat_rotate_inverse(self.base_quat_w, self._gravity_dir_w)
        self.joint_pos = qpos[:, self._qpos_idx]
        self.joint_vel = qvel[:, self._dof_idx]
        self.torque = sim.applied_torque.float()
        sensors = sim.sensordata.float()
        self.foot_pos_w = sensors[:, self._foot_pos_cols].view(-1, 4, 3)
        self.foot_vel_w = sensors[:, self._foot_vel_cols].view(-1, 4, 3)
        contact_now = sim.contact_force_max_n.float()
        foot_force = contact_now[:, self._foot_contact]
        self.foot_contact = foot_force > self.cfg.foot_contact_threshold_n
        self.foot_slip_contact = foot_force > self.cfg.slip_contact_threshold_n
        self.base_contact_force_n = contact_now[:, self._base_contact]

    def _update_feet(self) -> None:
        """Air-time and swing-height bookkeeping, once per policy step."""
        in_contact = self.foot_contact
        self.first_contact = (self.air_time_s > 0.0) & in_contact
        self.air_time_s += self.step_dt
        self.last_air_time_s = torch.where(self.first_contact, self.air_time_s, self.last_air_time_s)
        self.air_time_s = torch.where(in_contact, torch.zeros_like(self.air_time_s), self.air_time_s)
        self.touchdown_peak_m = self.peak_swing_height_m.clone()
        swing_height = self.foot_pos_w[..., 2]
        self.peak_swing_height_m = torch.where(in_contact, torch.zeros_like(swing_height),
                                               torch.maximum(self.peak_swing_height_m, swing_height))

    def _reward_terms(self) -> dict[str, tuple[float, torch.Tensor]]:
        cfg, w = self.cfg, self.cfg.rewards
        command_norm = torch.linalg.vector_norm(self.commands, dim=1)
        moving = command_norm > cfg.moving_command_norm
        lin_vel_z_weight = w.lin_vel_z_l2 * (cfg.curriculum.lin_vel_z_factor_after_switch if self.gait_terms_on else 1.0)
        terms = {
            "lin_vel_z_l2": (lin_vel_z_weight, lambda: R.lin_vel_z_l2(self.base_lin_vel_b)),
            "ang_vel_xy_l2": (w.ang_vel_xy_l2, lambda: R.ang_vel_xy_l2(self.base_ang_vel_b)),
            "flat_orientation_l2": (w.flat_orientation_l2, lambda: R.flat_orientation_l2(self.projected_gravity)),
            "joint_torques_l2": (w.joint_torques_l2, lambda: R.joint_torques_l2(self.torque)),
            "power": (w.power, lambda: R.power(self.torque, self.joint_vel)),
            "action_rate_l2": (w.action_rate_l2, lambda: R.action_rate_l2(self.actions, self.prev_actions)),
            "joint_pos_limits": (w.joint_pos_limits, lambda: R.joint_pos_limits(self.joint_pos, self.soft_limits)),
            "joint_vel_limits": (w.joint_vel_limits, lambda: R.joint_vel_limits(self.joint_vel, go2.VELOCITY_LIMIT_RAD_S)),
            "track_lin_vel_xy_exp": (w.track_lin_vel_xy_exp,
                                     lambda: R.track_lin_vel_xy_exp(self.commands, self.base_lin_vel_b, cfg.tracking_sharpness)),
            "track_ang_vel_z_exp": (w.track_ang_vel_z_exp,
                                    lambda: R.track_ang_vel_z_exp(self.commands, self.base_ang_vel_b, cfg.tracking_sharpness)),
            "joint_deviation_l2": (w.joint_deviation_l2, lambda: R.joint_deviation_l2(self.joint_pos, self.default_joint_pos)),
            "alive": (w.alive, lambda: torch.ones(self.num_envs, device=self.device)),
            "trot": (w.trot, lambda: R.trot(self.foot_contact, self.commands, cfg.trot_min_command_norm)),
            "stand_still": (w.stand_still, lambda: R.stand_still(self.foot_contact, self.commands, cfg.stand_still_max_command_norm)),
            "termination": (w.termination, lambda: self._died.float()),
        }
        if self.gait_terms_on:
            terms |= {
                "feet_slip": (w.feet_slip, lambda: R.feet_slip(self.foot_vel_w, self.foot_slip_contact, moving)),
                "feet_clearance": (w.feet_clearance,
                                   lambda: R.feet_clearance(self.foot_pos_w, self.foot_vel_w, cfg.feet_target_height_m)),
                "feet_height": (w.feet_height, lambda: R.feet_height(self.touchdown_peak_m, self.first_contact,
                                                                   cfg.feet_target_height_m, moving)),
                "feet_air_time": (w.feet_air_time, lambda: R.feet_air_time(self.last_air_time_s, self.first_contact,
                                                                        cfg.air_time_threshold_s, moving)),
            }
        return {name: (weight, fn()) for name, (weight, fn) in terms.items() if weight != 0.0}

    def _compute_died(self) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        base_hit = self.base_contact_force_n > self.cfg.base_contact_threshold_n
        tipped = -self.projected_gravity[:, 2] < self.cfg.min_upright_gravity_z
        return base_hit | tipped, {"base_contact": base_hit, "tilt": tipped}

    def _terminations(self) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        return self._died, self._died_reasons

    def _combine_rewards(self, terms, terminated, weighted=None) -> torch.Tensor:
        """The release's rule: the sum is clipped at zero, then the termination penalty is added."""
        weighted = self._weighted(terms) if weighted is None else weighted
        if "termination" not in terms:
            total = weighted.sum(dim=1)
            return total.clamp(min=0.0) if self.cfg.clip_reward_at_zero else total
        last = list(terms).index("termination")
        others = torch.cat([weighted[:, :last], weighted[:, last + 1:]], dim=1).sum(dim=1)
        if self.cfg.clip_reward_at_zero:
            others = others.clamp(min=0.0)
        return others + weighted[:, last]

    # -- resets and events ---------------------------------------------------------------------------
    def _reset_envs(self, env_ids: torch.Tensor) -> dict[str, float | torch.Tensor]:
        log = self._update_levels(env_ids) | self._update_command_ranges(env_ids)
        self.reset_robots(env_ids, self._rand(-math.pi, math.pi, (int(env_ids.numel()),)))
        self._resample_commands(env_ids)
        self.push_time_left_s.index_fill_(0, env_ids, self.cfg.domain_rand.push_interval_s)  # a scalar by index syncs
        return log

    def reset_robots(self, env_ids: torch.Tensor, yaw_rad: torch.Tensor) -> None:
        """Stand these robots at their world origin with heading yaw_rad (k,), joints near the default pose."""
        dr, k = self.cfg.domain_rand, int(env_ids.numel())
        sim = self.sim
        sim.reset(env_ids)
        qpos = sim.qpos[env_ids]
        spawn_xy, ground_z = self._spawn_ground(env_ids)
        qpos[:, 0:2] = spawn_xy.to(qpos)
        qpos[:, 2] = ground_z.to(qpos) + go2.BASE_INIT_HEIGHT_M
        qpos[:, 3:7] = quat_from_yaw(yaw_rad).to(qpos)
        scale = self._rand(*dr.reset_joint_scale_range, (k, go2.NUM_JOINTS)) if dr.enabled else 1.0
        joint_pos = torch.maximum(torch.minimum(self.default_joint_pos * scale, self.soft_limits[:, 1]), self.soft_limits[:, 0])
        qpos[:, self._qpos_idx] = joint_pos.to(qpos)
        sim.qpos[env_ids] = qpos
        sim.qvel.index_fill_(0, env_ids, 0.0)
        if dr.enabled:
            wrench = sim.xfrc_applied[env_ids]
            wrench[:, self._base_body, 0:3] = self._rand(-dr.external_force_n, dr.external_force_n, (k, 3)).to(wrench)
            wrench[:, self._base_body, 3:6] = self._rand(-dr.external_torque_nm, dr.external_torque_nm, (k, 3)).to(wrench)
            sim.xfrc_applied[env_ids] = wrench
        sim.forward(env_ids)
        self.spawn_xy[env_ids] = spawn_xy
        for buf in (self.actions, self.prev_actions, self.air_time_s, self.last_air_time_s, self.peak_swing_height_m):
            buf.index_fill_(0, env_ids, 0.0)
        self.first_contact.index_fill_(0, env_ids, False)
        self._refresh_kinematics()

    def _spawn_ground(self, env_ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Where these robots spawn, xy (k, 2) m, and the ground height there (k,) m: the world origin on the
        flat floor here; a terrain task picks tiles."""
        k = int(env_ids.numel())
        return torch.zeros(k, 2, device=self.device), torch.zeros(k, device=self.device)

    def drive(self, actions: torch.Tensor) -> torch.Tensor:
        """Step physics under joint actions (N, 12) outside this env's own rewards and resets (an upper
        module's env drives the robot this way); returns the unstable mask (N,)."""
        unstable = self._apply_actions(actions)
        self._refresh_kinematics()
        return unstable

    def _update_levels(self, env_ids: torch.Tensor) -> dict[str, float | torch.Tensor]:
        cur = self.cfg.curriculum
        walked = torch.linalg.vector_norm(self.base_pos_w[env_ids, :2] - self.spawn_xy[env_ids], dim=1)
        down = self._demoted(env_ids, walked)
        level = self.levels[env_ids] + ((walked > cur.promote_distance_m) & ~down).long() - down.long()
        beyond = level >= cur.num_levels
        random_level = torch.randint(0, cur.num_levels, level.shape, generator=self.generator, device=self.device)
        self.levels[env_ids] = torch.where(beyond, random_level, level.clamp(min=0))
        mean_level = self.levels.float().mean()
        if not self.gait_terms_on:  # a host read at each reset until the switch, none after it
            self.gait_terms_on = float(mean_level) >= cur.gait_switch_mean_level
        return {"/curriculum/mean_level": mean_level, "/curriculum/gait_terms_on": float(self.gait_terms_on)}

    def _demoted(self, env_ids: torch.Tensor, walked_m: torch.Tensor) -> torch.Tensor:
        """Which of these ending episodes (k,) go one level down: those that walked less than the demotion distance."""
        return walked_m < self.cfg.curriculum.demote_distance_m

    def _update_command_ranges(self, env_ids: torch.Tensor) -> dict[str, float]:
        """Grow the command ranges when the episodes ending now track well (CommandCurriculumCfg)."""
        cc, w = self.cfg.command_curriculum, self.cfg.rewards
        log = {"/curriculum/lin_range_fraction": self.lin_range_fraction,
               "/curriculum/yaw_range_fraction": self.yaw_range_fraction}
        if not cc.enabled or self._curriculum_wait_s > 0.0 or "track_lin_vel_xy_exp" not in self._sum_names \
                or (self.lin_range_fraction, self.yaw_range_fraction) == (1.0, 1.0):  # grown: no host reads
            return log
        env_ids = env_ids[self.episode_length_buf[env_ids] >= cc.min_episode_fraction * self.max_episode_length]
        if env_ids.numel() == 0:
            return log
        episode_s = (self.episode_length_buf[env_ids].float() * self.step_dt).clamp(min=self.step_dt)
        per_s = lambda name: float((self.episode_sum(name)[env_ids] / episode_s).mean())  # noqa: E731
        lin, yaw = self.lin_range_fraction, self.yaw_range_fraction
        if w.track_lin_vel_xy_exp > 0.0:
            self.lin_range_fraction = next_range_fraction(lin, per_s("track_lin_vel_xy_exp") / w.track_lin_vel_xy_exp,
                                                          cc.step, cc.threshold)
        if w.track_ang_vel_z_exp > 0.0:
            self.yaw_range_fraction = next_range_fraction(yaw, per_s("track_ang_vel_z_exp") / w.track_ang_vel_z_exp,
                                                          cc.step, cc.threshold)
        if (lin, yaw) != (self.lin_range_fraction, self.yaw_range_fraction):
            self._curriculum_wait_s = cc.cooldown_s
        return log

    def command_ranges(self) -> tuple[tuple[float, float], ...]:
        """Current (v_x, v_y, w_z) sampling ranges: CommandCfg's, scaled by the curriculum."""
        c = self.cfg.commands
        return (scale_range(c.lin_vel_x_range_m_s, self.lin_range_fraction),
                scale_range(c.lin_vel_y_range_m_s, self.lin_range_fraction),
                scale_range(c.ang_vel_z_range_rad_s, self.yaw_range_fraction))

    def _draw_commands(self, n: int) -> tuple[torch.Tensor, torch.Tensor]:
        """``n`` fresh commands (n, 3) from the current ranges and their hold times (n,) s."""
        c = self.cfg.commands
        commands = sample_velocity_commands(n, self.command_ranges(), c.keep_prob, self.generator, self.device,
                                            c.standing_prob)
        return commands, self._rand(*c.resample_interval_s, (n,))

    def _resample_commands(self, env_ids: torch.Tensor) -> None:
        self.commands[env_ids], self.command_time_left_s[env_ids] = self._draw_commands(int(env_ids.numel()))

    def _step_events(self) -> None:
        # every env draws a fresh command and push at every step and the due ones take them: the indices of the due
        # envs would be a host sync per event per step on CUDA
        n = self.num_envs
        self._curriculum_wait_s -= self.step_dt
        self.command_time_left_s -= self.step_dt
        due = self.command_time_left_s <= 0.0
        fresh, intervals_s = self._draw_commands(n)
        self.commands.copy_(torch.where(due[:, None], fresh, self.commands))
        self.command_time_left_s.copy_(torch.where(due, intervals_s, self.command_time_left_s))
        dr = self.cfg.domain_rand
        if not dr.enabled or dr.push_vel_m_s <= 0.0:
            return
        self.push_time_left_s -= self.step_dt
        push = self.push_time_left_s <= 0.0
        kick = self._rand(-dr.push_vel_m_s, dr.push_vel_m_s, (n, 2)) * push[:, None]
        self.sim.qvel[:, 0:2] += kick.to(self.sim.qvel)
        self.push_time_left_s.masked_fill_(push, dr.push_interval_s)

    def set_commands(self, commands: torch.Tensor) -> TensorDict:
        """Hold these commands (N, 3) from now on (no resampling); return the refreshed observations."""
        self.commands[:] = commands.to(self.device)
        self.command_time_left_s.fill_(float("inf"))
        self._obs = self._observations()
        return self._obs

    # -- observations --------------------------------------------------------------------------------
    def actor_obs_clean(self) -> torch.Tensor:
        """Noise-free actor observation (N, 45), scaled."""
        raw = torch.cat([
            self.base_ang_vel_b, self.projected_gravity, self.commands,
            self.joint_pos - self.default_joint_pos, self.joint_vel, self.actions,
        ], dim=1)
        return raw * self._obs_scales

    def _observations(self) -> TensorDict:
        clean = self.actor_obs_clean()
        noise = (2.0 * torch.rand(clean.shape, generator=self.generator, device=self.device) - 1.0) * self._obs_noise
        # foot sensors and body poses both describe the state before the last substep
        base_then = self.sim.body_pos_w[:, self._base_body].float()
        foot_rel = self.foot_pos_w - base_then[:, None, :]
        critic = torch.cat([
            clean, self.base_lin_vel_b * 2.0, self.foot_contact.float(), self.torque / go2.TORQUE_LIMIT_NM,
            self.foot_vel_w.reshape(self.num_envs, -1), foot_rel.reshape(self.num_envs, -1),
        ], dim=1)
        return TensorDict({"actor": clean + noise, "critic": critic}, batch_size=[self.num_envs], device=self.device)

    # -- curriculum state for checkpoints ------------------------------------------------------------
    def state_dict(self) -> dict:
        return {"levels": self.levels.cpu(), "gait_terms_on": self.gait_terms_on,
                "lin_range_fraction": self.lin_range_fraction, "yaw_range_fraction": self.yaw_range_fraction}

    def load_state_dict(self, state: dict) -> None:
        """Levels carry over when the env count is unchanged; the gait switch always does."""
        levels = state.get("levels")
        if levels is not None and levels.shape == self.levels.shape:
            self.levels.copy_(levels)
        self.gait_terms_on = bool(state.get("gait_terms_on", False))
        # a checkpoint from before the command curriculum trained on the full ranges
        self.lin_range_fraction = float(state.get("lin_range_fraction", 1.0))
        self.yaw_range_fraction = float(state.get("yaw_range_fraction", 1.0))
