"""Configuration of the locomotion task (reasan.tasks.loco): commands and their curriculum, domain
randomisation, observation noise, reward weights, terrain-level curriculum; the release's second stage."""

from __future__ import annotations

from dataclasses import dataclass, field

from reasan.interface import LOCO_COMMAND_HIGH, LOCO_COMMAND_LOW


@dataclass
class CommandCfg:
    """The defaults are the box that commands are clamped into in front of a frozen loco (reasan.interface)."""

    lin_vel_x_range_m_s: tuple[float, float] = (LOCO_COMMAND_LOW[0], LOCO_COMMAND_HIGH[0])
    lin_vel_y_range_m_s: tuple[float, float] = (LOCO_COMMAND_LOW[1], LOCO_COMMAND_HIGH[1])
    ang_vel_z_range_rad_s: tuple[float, float] = (LOCO_COMMAND_LOW[2], LOCO_COMMAND_HIGH[2])
    keep_prob: tuple[float, float, float] = (0.8, 0.5, 0.5)
    """Each component is kept with this probability, else zeroed."""
    resample_interval_s: tuple[float, float] = (4.0, 4.0)
    """Commands are resampled after U(a, b) seconds and at reset."""
    standing_prob: float = 0.1
    """A whole command is zero with this probability (beyond the per-component zeroing, which alone
    leaves only 5 % standing): the policy must also learn to stand still without yaw drift."""


@dataclass
class CommandCurriculumCfg:
    """Command ranges start at ``start_fraction`` of CommandCfg's and grow by ``step`` once the episodes
    ending show tracking above ``threshold`` (of the term's maximum), separately for the linear and the
    yaw-rate ranges; at most one step per ``cooldown_s`` of simulated time. The sharp exp(-4 e^2) tracking
    kernels give almost no gradient 1 rad/s from the target, so a policy that starts with the full +-3 rad/s
    range learns to ignore large yaw commands; growing the range keeps commands within reach.

    Only episodes that lasted ``min_episode_fraction`` of the episode length count (early falls say nothing
    about tracking). The gait makes the instantaneous yaw rate swing about its mean, and E[exp(-4 e^2)] of a
    swing of std s is 1/sqrt(1 + 8 s^2): 0.5 is a swing of 0.6 rad/s, within reach, where 0.75 would already
    ask for the final accuracy (a CPU run held the yaw range at 0.3 for 500 iterations at 0.54)."""

    enabled: bool = True
    start_fraction: float = 0.3
    step: float = 0.1
    threshold: float = 0.5
    cooldown_s: float = 20.0
    min_episode_fraction: float = 0.5


@dataclass
class DomainRandCfg:
    enabled: bool = True
    base_mass_offset_kg: tuple[float, float] = (-1.0, 2.0)
    base_com_offset_m: tuple[float, float, float] = (0.05, 0.05, 0.02)
    friction_range: tuple[float, float] = (0.2, 1.25)
    kp_scale_range: tuple[float, float] = (0.9, 1.1)
    kd_scale_range: tuple[float, float] = (0.9, 1.1)
    motor_strength_range: tuple[float, float] = (0.9, 1.1)
    push_interval_s: float = 5.0
    push_vel_m_s: float = 1.0
    external_force_n: float = 1.0
    external_torque_nm: float = 1.0
    reset_joint_scale_range: tuple[float, float] = (0.6, 1.4)


@dataclass
class NoiseCfg:
    """Uniform noise U(-n, n) added to the scaled observation terms."""

    enabled: bool = True
    ang_vel: float = 0.2
    gravity: float = 0.05
    joint_pos: float = 0.01
    joint_vel: float = 0.75


@dataclass
class RewardWeights:
    lin_vel_z_l2: float = -2.0
    ang_vel_xy_l2: float = -0.05
    flat_orientation_l2: float = -5.0
    joint_torques_l2: float = -2e-4
    power: float = -1e-3
    action_rate_l2: float = -0.01
    joint_pos_limits: float = -10.0
    joint_vel_limits: float = -10.0
    track_lin_vel_xy_exp: float = 2.0
    track_ang_vel_z_exp: float = 1.0
    joint_deviation_l2: float = -1.0
    alive: float = 0.2
    trot: float = 1.0
    termination: float = -200.0
    stand_still: float = 0.0
    feet_slip: float = -1.0
    feet_clearance: float = -2.0
    feet_height: float = -2.0
    feet_air_time: float = 10.0


@dataclass
class CurriculumCfg:
    """Distance-walked levels; their mean switches on the gait terms for all envs (the release's switch)."""

    num_levels: int = 10
    promote_distance_m: float = 4.0
    demote_distance_m: float = 1.0
    gait_switch_mean_level: float = 1.0
    lin_vel_z_factor_after_switch: float = 5.0


@dataclass
class LocoEnvCfg:
    num_envs: int = 4096
    seed: int = 0
    backend: str | None = None
    """Physics backend: cpu or warp; None = warp when CUDA and mujoco_warp are present."""
    sim_device: str = "cuda"
    """Device of the warp backend ('cpu' runs warp's CPU kernels, for tests); the cpu backend ignores it."""
    num_threads: int = 0
    """CPU backend threads; 0 = all cores."""
    episode_length_s: float = 20.0
    commands: CommandCfg = field(default_factory=CommandCfg)
    command_curriculum: CommandCurriculumCfg = field(default_factory=CommandCurriculumCfg)
    domain_rand: DomainRandCfg = field(default_factory=DomainRandCfg)
    noise: NoiseCfg = field(default_factory=NoiseCfg)
    rewards: RewardWeights = field(default_factory=RewardWeights)
    curriculum: CurriculumCfg = field(default_factory=CurriculumCfg)
    base_contact_threshold_n: float = 1.0
    contact_history_substeps: int = 3
    min_upright_gravity_z: float = 0.25
    """Terminate when -g_z (the cosine of the tilt) falls below this."""
    foot_contact_threshold_n: float = 0.5
    slip_contact_threshold_n: float = 0.05
    feet_target_height_m: float = 0.15
    air_time_threshold_s: float = 0.15
    tracking_sharpness: float = 4.0
    moving_command_norm: float = 0.01
    trot_min_command_norm: float = 0.1
    stand_still_max_command_norm: float = 0.2
    clip_reward_at_zero: bool = True


def loco_stage2_cfg() -> LocoEnvCfg:
    """The release's second stage: heavier payloads, stronger pushes, w_z +-2, stand-still penalty."""
    cfg = LocoEnvCfg()
    cfg.domain_rand.base_mass_offset_kg = (-2.0, 5.0)
    cfg.domain_rand.push_interval_s = 2.0
    cfg.domain_rand.push_vel_m_s = 1.5
    cfg.commands.ang_vel_z_range_rad_s = (-2.0, 2.0)
    cfg.commands.resample_interval_s = (2.0, 3.0)
    cfg.rewards.stand_still = -10.0
    return cfg
