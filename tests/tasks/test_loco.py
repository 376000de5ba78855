"""LocoEnv: observation layout and scales, action bookkeeping, reward rule, resets, instability handling."""

from __future__ import annotations


import mujoco
import numpy as np
import pytest
import torch

from reasan.geometry import quat_rotate_inverse
from reasan.robots.go2 import go2
from reasan.interface import LOCO_COMMAND_SCALE
from reasan.interface import LOCO_OBS_DIM, LOCO_OBS_LAYOUT
from reasan.tasks.loco import CRITIC_OBS_DIM, LocoEnv
from reasan.tasks.loco_cfg import LocoEnvCfg, loco_stage2_cfg
from reasan.tasks.registry import TASKS, get_task
from reasan.errors import ReasanError
from host_reads import ScalarReads

DT = go2.POLICY_DT_S


def slices():
    out, start = {}, 0
    for name, size, _ in LOCO_OBS_LAYOUT:
        out[name] = slice(start, start + size)
        start += size
    return out


S = slices()


def sim_truth(env):
    """Joint state, body-frame velocities and projected gravity straight from the MuJoCo state."""
    sim, model = env.sim, env.sim.model
    qpos, qvel = sim.qpos.numpy(), sim.qvel.numpy()
    q = qpos[:, go2.joint_qpos_indices(model)]
    qd = qvel[:, go2.joint_dof_indices(model)]
    grav, lin_b = [], []
    for i in range(env.num_envs):
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, qpos[i, 3:7])
        rot = rot.reshape(3, 3)
        grav.append(rot.T @ np.array([0.0, 0.0, -1.0]))
        lin_b.append(rot.T @ qvel[i, 0:3])
    return q, qd, qvel[:, 3:6], np.array(grav), np.array(lin_b)


@pytest.fixture
def clean_env(make_loco_cfg):
    return LocoEnv(make_loco_cfg(4, clean=True))


def test_layout_sizes():
    assert LOCO_OBS_DIM == 45 and CRITIC_OBS_DIM == 88
    assert [name for name, _, _ in LOCO_OBS_LAYOUT] == [
        "base_ang_vel_b", "projected_gravity", "command_lin_vel_xy", "command_ang_vel_z",
        "joint_pos_minus_default", "joint_vel", "last_action"]
    assert LOCO_COMMAND_SCALE == (2.0, 2.0, 0.25)


def test_clean_observation_slices_match_sim_state(clean_env):
    env = clean_env
    g = torch.Generator().manual_seed(0)
    obs = env.get_observations()
    assert obs["actor"].shape == (4, 45) and obs["critic"].shape == (4, 88)
    last = None
    for _ in range(15):
        last = 0.3 * torch.randn(4, 12, generator=g)
        obs, rew, dones, _ = env.step(last)
    assert not dones.any()
    cmd = torch.tensor([[1.0, -0.5, 2.0], [0.0, 0.0, 0.0], [-1.0, 1.5, -3.0], [2.5, 0.0, 0.4]])
    obs = env.set_commands(cmd)
    actor, critic = obs["actor"].numpy(), obs["critic"].numpy()
    q, qd, ang_b, grav, lin_b = sim_truth(env)
    tol = dict(rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(actor[:, S["base_ang_vel_b"]], ang_b * 0.25, **tol)
    np.testing.assert_allclose(actor[:, S["projected_gravity"]], grav, **tol)
    np.testing.assert_allclose(actor[:, 6:9], (cmd * torch.tensor([2.0, 2.0, 0.25])).numpy(), **tol)
    np.testing.assert_allclose(actor[:, 9:21], q - go2.DEFAULT_JOINT_POS_RAD, **tol)
    np.testing.assert_allclose(actor[:, 21:33], qd * 0.05, **tol)
    np.testing.assert_allclose(actor[:, 33:45], last.numpy(), **tol)
    # critic = clean actor obs + privileged terms
    np.testing.assert_allclose(critic[:, :45], actor)
    np.testing.assert_allclose(critic[:, 45:48], lin_b * 2.0, **tol)
    assert set(np.unique(critic[:, 48:52]).tolist()) <= {0.0, 1.0}
    np.testing.assert_allclose(critic[:, 52:64], env.sim.applied_torque.numpy() / 23.5, **tol)
    assert np.abs(critic[:, 52:64]).max() <= 1.0


def test_standing_with_zero_actions_gravity_and_feet(clean_env):
    env = clean_env
    for _ in range(50):  # 1 s from the 0.4 m spawn
        obs, _, dones, _ = env.step(torch.zeros(4, 12))
        assert not dones.any()
    actor, critic = obs["actor"], obs["critic"]
    torch.testing.assert_close(actor[:, 3:6], torch.tensor([[0.0, 0.0, -1.0]]).expand(4, 3), atol=0.05, rtol=0)
    assert (env.base_pos_w[:, 2] > 0.2).all()
    assert (critic[:, 48:52] == 1.0).all()  # all four feet in contact
    # foot positions relative to the base, in the base frame: FL, FR, RL, RR order
    rel_b = quat_rotate_inverse(env.base_quat_w[:, None, :].expand(4, 4, 4), critic[:, 76:88].view(4, 4, 3))
    x, y, z = rel_b.unbind(-1)
    assert (x[:, :2] > 0.1).all() and (x[:, 2:] < -0.1).all()
    assert (y[:, [0, 2]] > 0.05).all() and (y[:, [1, 3]] < -0.05).all()
    assert (z < -0.15).all()


def test_noisy_observation_within_configured_bounds(make_loco_cfg):
    cfg = make_loco_cfg(8, clean=True)
    cfg.noise.enabled = True
    env = LocoEnv(cfg)
    obs = None
    for _ in range(5):
        obs, _, _, _ = env.step(0.2 * torch.ones(8, 12))
    diff = (obs["actor"] - obs["critic"][:, :45]).abs()
    n = cfg.noise
    bounds = {"base_ang_vel_b": n.ang_vel, "projected_gravity": n.gravity, "command_lin_vel_xy": 0.0,
              "command_ang_vel_z": 0.0, "joint_pos_minus_default": n.joint_pos, "joint_vel": n.joint_vel,
              "last_action": 0.0}
    for name, bound in bounds.items():
        d = diff[:, S[name]]
        assert d.max() <= bound + 1e-6, name
        if bound > 0:
            assert d.max() > 0.2 * bound, f"{name}: noise missing"
        else:
            assert d.max() == 0.0, name
    torch.testing.assert_close(obs["critic"][:, :45], env.actor_obs_clean())


def test_actions_and_prev_actions_after_two_steps(clean_env):
    env = clean_env
    a1 = torch.linspace(-1, 1, 48).view(4, 12)
    a2 = torch.linspace(1, -0.5, 48).view(4, 12)
    env.step(a1)
    obs, _, _, _ = env.step(a2)
    torch.testing.assert_close(env.actions, a2)
    torch.testing.assert_close(env.prev_actions, a1)
    torch.testing.assert_close(obs["actor"][:, 33:45], a2)


def test_targets_follow_smoothed_scaled_action(make_loco_cfg):
    """A held action drives the joints to q0 + scale * a (both smoothing inputs equal)."""
    cfg = make_loco_cfg(2, clean=True)
    env = LocoEnv(cfg)
    # hold the robot in the air so the joints settle at the target (gravity on the legs only)
    a = torch.zeros(2, 12)
    a[:, 4:8] = 1.0    # thighs +0.25 rad
    a[:, 0:4] = -1.0   # hips -0.125 rad
    for _ in range(40):
        env.sim.qpos[:, 0:3] = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
        env.sim.qpos[:, 3:7] = torch.tensor([1.0, 0.0, 0.0, 0.0], dtype=torch.float64)
        env.sim.qvel[:, 0:6] = 0.0
        env.step(a)
    target = torch.tensor(go2.DEFAULT_JOINT_POS_RAD, dtype=torch.float32) + torch.tensor(go2.action_scales(),
                                                                                         dtype=torch.float32) * a
    torch.testing.assert_close(env.joint_pos, target, atol=0.05, rtol=0)


def test_combine_rewards_clip_then_termination(clean_env):
    env = clean_env
    terms = {
        "a": (2.0, torch.tensor([1.0, 0.0, -1.0, 0.5])),
        "b": (-1.0, torch.tensor([0.5, 0.5, 0.5, 3.0])),
        "termination": (-200.0, torch.tensor([0.0, 1.0, 0.0, 1.0])),
    }
    died = torch.tensor([False, True, False, True])
    # pre-clip sums: [1.5, -0.5, -2.5, -2.0] * dt -> clipped [0.03, 0, 0, 0]; termination -4 on envs 1, 3
    torch.testing.assert_close(env._combine_rewards(terms, died), torch.tensor([0.03, -4.0, 0.0, -4.0]))
    env.cfg.clip_reward_at_zero = False
    torch.testing.assert_close(env._combine_rewards(terms, died), torch.tensor([0.03, -4.01, -0.05, -4.04]))


def test_step_reward_is_combined_terms(clean_env):
    env = clean_env
    env.set_commands(torch.tensor([[0.5, 0.0, 0.0]] * 4))
    for _ in range(3):
        _, rew, dones, _ = env.step(0.1 * torch.ones(4, 12))
    assert not dones.any()
    terms = env._reward_terms()  # same state: recompute
    assert {"track_lin_vel_xy_exp", "alive", "termination", "trot", "action_rate_l2"} <= set(terms)
    assert "stand_still" not in terms  # zero weight in stage 1
    assert "feet_air_time" not in terms  # gait terms off at level 0
    expected = sum(w * v * DT for name, (w, v) in terms.items() if name != "termination").clamp(min=0.0)
    torch.testing.assert_close(rew, expected)
    assert (rew >= 0).all()


def test_nan_state_is_reset_and_counted(make_loco_cfg):
    env = LocoEnv(make_loco_cfg(4, clean=False))
    env.step(torch.zeros(4, 12))
    env.sim.qvel[0] = float("nan")
    obs, rew, dones, extras = env.step(torch.zeros(4, 12))
    assert torch.isfinite(obs["actor"]).all() and torch.isfinite(obs["critic"]).all()
    assert torch.isfinite(rew).all() and rew[0] == 0.0
    assert bool(dones[0]) and bool(extras["time_outs"][0])
    assert not dones[1:].any()
    assert env.unstable_resets >= 1
    assert extras["log"]["/sim/unstable_resets_total"] >= 1
    assert int(env.episode_length_buf[0]) == 0 and int(env.episode_length_buf[1]) == 2
    assert torch.isfinite(env.sim.qpos[0]).all()
    assert float(env.sim.qpos[0, 2]) == pytest.approx(go2.BASE_INIT_HEIGHT_M)
    # the env keeps running afterwards
    obs, rew, dones, extras = env.step(torch.zeros(4, 12))
    assert torch.isfinite(rew).all() and not extras["time_outs"].any()


def test_repeated_nan_in_same_world_is_counted_each_time(make_loco_cfg):
    env = LocoEnv(make_loco_cfg(2, clean=True))
    for k in range(1, 3):
        env.sim.qvel[0] = float("nan")
        _, _, dones, extras = env.step(torch.zeros(2, 12))
        assert bool(dones[0]) and bool(extras["time_outs"][0])
        assert env.unstable_resets == k


def test_tilted_robot_terminates_with_penalty(clean_env):
    env = clean_env
    env.sim.qpos[:, 2] = 0.5
    env.sim.qpos[:, 3:7] = torch.tensor([0.0, 1.0, 0.0, 0.0], dtype=torch.float64)  # upside down
    env.sim.forward()
    obs, rew, dones, extras = env.step(torch.zeros(4, 12))
    assert dones.all() and not extras["time_outs"].any()
    assert extras["log"]["/termination/tilt"] == 1.0
    assert extras["log"]["/termination/time_out"] == 0.0
    positive = sum(getattr(env.cfg.rewards, k) for k in ("track_lin_vel_xy_exp", "track_ang_vel_z_exp", "alive", "trot"))
    assert (rew >= -200.0 * DT - 1e-6).all() and (rew <= -200.0 * DT + positive * DT + 1e-6).all()
    # reset put them back upright at the spawn height
    assert (obs["actor"][:, 5] < -0.99).all()
    torch.testing.assert_close(env.base_pos_w[:, 2], torch.full((4,), go2.BASE_INIT_HEIGHT_M))


def test_episode_time_out(make_loco_cfg):
    cfg = make_loco_cfg(4, clean=True)
    cfg.episode_length_s = 0.1  # 5 policy steps
    env = LocoEnv(cfg)
    assert env.max_episode_length == 5
    for _ in range(4):
        _, _, dones, extras = env.step(torch.zeros(4, 12))
        assert not dones.any()
    _, _, dones, extras = env.step(torch.zeros(4, 12))
    assert dones.all() and extras["time_outs"].all()
    assert extras["log"]["/termination/time_out"] == 1.0
    assert (env.episode_length_buf == 0).all()
    assert "/episode_reward/alive" in extras["log"]
    # alive term logged per second of episode: weight 0.2
    assert extras["log"]["/episode_reward/alive"] == pytest.approx(0.2, rel=1e-5)


def test_reset_pose_and_command_ranges(make_loco_cfg):
    env = LocoEnv(make_loco_cfg(16, clean=True))
    torch.testing.assert_close(env.base_pos_w, torch.tensor([[0.0, 0.0, 0.4]]).expand(16, 3))
    torch.testing.assert_close(env.joint_pos, env.default_joint_pos.expand(16, 12))
    assert (env.sim.qvel == 0).all() and (env.actions == 0).all()
    yaw_quat = env.base_quat_w
    assert (yaw_quat[:, 1:3] == 0).all()  # yaw only
    c = env.cfg.commands
    assert (env.commands[:, 0] >= c.lin_vel_x_range_m_s[0]).all() and (env.commands[:, 0] <= c.lin_vel_x_range_m_s[1]).all()
    assert (env.commands[:, 1].abs() <= 1.5).all() and (env.commands[:, 2].abs() <= 3.0).all()


def test_set_commands_are_held(clean_env):
    env = clean_env
    cmd = torch.tensor([[0.3, 0.1, -0.2]] * 4)
    env.set_commands(cmd)
    for _ in range(5):
        env.step(torch.zeros(4, 12))
    torch.testing.assert_close(env.commands, cmd)


def test_domain_randomization_ranges(make_loco_cfg):
    env = LocoEnv(make_loco_cfg(8, clean=False))
    sim, dr = env.sim, env.cfg.domain_rand
    assert (sim.kp >= 35 * 0.9 - 1e-9).all() and (sim.kp <= 35 * 1.1 + 1e-9).all()
    assert (sim.kd >= 0.5 * 0.9 - 1e-9).all() and (sim.kd <= 0.5 * 1.1 + 1e-9).all()
    assert (sim.motor_strength >= 0.9 - 1e-9).all() and (sim.motor_strength <= 1.1 + 1e-9).all()
    assert sim.kp.unique().numel() > 1
    base = sim.body_index("base")
    nominal = float(sim.model.body_mass[base])
    mass = sim.model_field("body_mass")[:, base]
    assert ((mass - nominal) >= dr.base_mass_offset_kg[0] - 1e-6).all()
    assert ((mass - nominal) <= dr.base_mass_offset_kg[1] + 1e-6).all()
    assert mass.unique().numel() == 8
    friction = sim.model_field("geom_friction")[:, env._robot_geoms, 0]
    assert (friction >= 0.2 - 1e-6).all() and (friction <= 1.25 + 1e-6).all()
    # reset joint positions scaled but kept inside the soft limits
    assert (env.joint_pos >= env.soft_limits[:, 0] - 1e-6).all() and (env.joint_pos <= env.soft_limits[:, 1] + 1e-6).all()


def test_clean_cfg_uses_nominal_gains(clean_env):
    sim = clean_env.sim
    assert (sim.kp == go2.KP_NOMINAL).all() and (sim.kd == go2.KD_NOMINAL).all()
    assert (sim.motor_strength == 1.0).all()


def test_curriculum_state_round_trip(make_loco_cfg):
    env = LocoEnv(make_loco_cfg(4, clean=True))
    env.levels[:] = torch.tensor([1, 2, 3, 4])
    env.gait_terms_on = True
    state = env.state_dict()
    other = LocoEnv(make_loco_cfg(4, clean=True))
    other.load_state_dict(state)
    assert other.levels.tolist() == [1, 2, 3, 4] and other.gait_terms_on
    # gait terms join the reward once switched on
    other.step(torch.zeros(4, 12))
    assert {"feet_air_time", "feet_height", "feet_slip", "feet_clearance"} <= set(other._sum_names)


def test_stage2_cfg_and_registry():
    s2 = loco_stage2_cfg()
    s1 = LocoEnvCfg()
    assert s2.rewards.stand_still == -10.0 and s1.rewards.stand_still == 0.0
    assert s2.domain_rand.base_mass_offset_kg == (-2.0, 5.0)
    assert s2.domain_rand.push_interval_s == 2.0 and s2.domain_rand.push_vel_m_s == 1.5
    assert s2.commands.ang_vel_z_range_rad_s == (-2.0, 2.0)
    assert s2.commands.resample_interval_s == (2.0, 3.0)
    assert {"loco", "loco-stage2", "shield", "shield-stage2", "nav"} <= set(TASKS)
    assert get_task("loco-stage2").env_cfg() == s2
    assert get_task("loco").family == get_task("loco-stage2").family == "loco"
    with pytest.raises(ReasanError, match="valid tasks: loco, loco-stage2"):
        get_task("walk")


def test_curriculum_promotes_and_demotes_by_distance(make_loco_cfg):
    env = LocoEnv(make_loco_cfg(4, clean=True))
    assert not env.gait_terms_on
    env.levels[:] = torch.tensor([2, 2, 0, 9])
    env.sim.qpos[:, 0] = torch.tensor([5.0, 2.0, 0.5, 4.5], dtype=torch.float64)  # walked distance from spawn (0, 0)
    env._refresh_kinematics()
    log = env._reset_envs(torch.arange(4))
    levels = env.levels.tolist()
    assert levels[:3] == [3, 2, 0]  # promoted (> 4 m), kept (1..4 m), demoted but clamped at 0
    assert 0 <= levels[3] < env.cfg.curriculum.num_levels  # beyond the top level: a random level
    assert env.gait_terms_on  # mean level >= 1 switches the gait terms on
    assert log["/curriculum/gait_terms_on"] == 1.0
    assert log["/curriculum/mean_level"] == pytest.approx(float(env.levels.float().mean()))


def test_only_due_envs_take_a_new_command_and_a_push(make_loco_cfg):
    cfg = make_loco_cfg(4, clean=False)
    cfg.commands.keep_prob, cfg.commands.standing_prob = (1.0, 1.0, 1.0), 0.0
    env = LocoEnv(cfg)
    env.reset()
    commands, qvel = env.commands.clone(), env.sim.qvel.clone()
    env.command_time_left_s.copy_(torch.tensor([DT / 2, 10.0, DT / 2, 10.0]))
    env.push_time_left_s.copy_(torch.tensor([10.0, DT / 2, 10.0, 10.0]))
    with ScalarReads() as reads:  # no read of the device: on CUDA each would be a host sync
        env._step_events()
    assert not reads.counts
    changed = (env.commands != commands).any(dim=1)
    assert changed.tolist() == [True, False, True, False]
    assert (env.command_time_left_s[[0, 2]] >= cfg.commands.resample_interval_s[0]).all()
    kicked = (env.sim.qvel[:, 0:2] != qvel[:, 0:2]).any(dim=1)
    assert kicked.tolist() == [False, True, False, False]
    assert env.sim.qvel[1, 0:2].abs().max() <= cfg.domain_rand.push_vel_m_s
    assert torch.equal(env.sim.qvel[:, 2:], qvel[:, 2:])
    assert env.push_time_left_s[1] == cfg.domain_rand.push_interval_s


def test_episode_sums_follow_terms_that_switch_on_and_off(clean_env):
    env = clean_env
    env.reset()
    one = torch.ones(4, 1)
    env._accumulate_episode_sums(("alive",), one)
    env._accumulate_episode_sums(("alive", "trot"), torch.cat([one, 2 * one], dim=1))
    env._accumulate_episode_sums(("trot",), 3 * one)  # "alive" off for a step: its sum stays
    torch.testing.assert_close(env.episode_sum("alive"), torch.full((4,), 2.0))
    torch.testing.assert_close(env.episode_sum("trot"), torch.full((4,), 5.0))
    log = {}
    env.episode_length_buf.fill_(50)  # 1 s at 50 Hz
    env._reset_and_log(torch.tensor([1, 2]), log)
    assert float(log["/episode_reward/trot"]) == pytest.approx(5.0)
    assert env.episode_sum("trot").tolist() == [5.0, 0.0, 0.0, 5.0]
