"""Velocity-command sampling and the command-range curriculum."""

import pytest
import torch

from reasan.tasks.commands import next_range_fraction, sample_velocity_commands, scale_range
from reasan.tasks.loco import LocoEnv
from reasan.tasks.loco_cfg import LocoEnvCfg


def test_samples_stay_in_range_and_standing_commands_are_all_zero():
    gen = torch.Generator().manual_seed(0)
    ranges = ((-1.0, 2.5), (-1.5, 1.5), (-3.0, 3.0))
    cmd = sample_velocity_commands(20000, ranges, (1.0, 1.0, 1.0), gen, "cpu", standing_prob=0.25)
    for k, (low, high) in enumerate(ranges):
        assert float(cmd[:, k].min()) >= low and float(cmd[:, k].max()) <= high
    standing = (cmd == 0.0).all(dim=1).float().mean()
    assert abs(float(standing) - 0.25) < 0.02
    none = sample_velocity_commands(20000, ranges, (1.0, 1.0, 1.0), gen, "cpu")
    assert not bool((none == 0.0).all(dim=1).any())


def test_range_fraction_grows_only_on_good_tracking_and_stops_at_one():
    assert scale_range((-1.0, 2.5), 0.4) == (-0.4, 1.0)
    assert next_range_fraction(0.3, 0.5, 0.1, 0.75) == 0.3
    assert abs(next_range_fraction(0.3, 0.8, 0.1, 0.75) - 0.4) < 1e-12
    assert next_range_fraction(0.95, 0.9, 0.1, 0.75) == 1.0


def _env(**curriculum) -> LocoEnv:
    cfg = LocoEnvCfg(num_envs=4, backend="cpu", num_threads=1, episode_length_s=0.1)
    for key, value in curriculum.items():
        setattr(cfg.command_curriculum, key, value)
    return LocoEnv(cfg)


def test_loco_commands_start_narrow_and_widen_when_tracked():
    env = _env(start_fraction=0.3, cooldown_s=0.0, threshold=0.0)  # any tracking promotes
    assert env.command_ranges()[2] == pytest.approx((-0.9, 0.9))
    assert float(env.commands[:, 2].abs().max()) <= 0.9
    for _ in range(40):  # 0.1 s episodes: resets every 5 steps
        env.step(torch.zeros(4, 12))
    assert env.yaw_range_fraction == 1.0 and env.lin_range_fraction == 1.0
    assert env.command_ranges()[0] == env.cfg.commands.lin_vel_x_range_m_s
    restored = _env()
    restored.load_state_dict(env.state_dict())
    assert restored.yaw_range_fraction == 1.0


def test_loco_curriculum_holds_when_tracking_is_poor():
    env = _env(start_fraction=0.3, cooldown_s=0.0, threshold=1.01)  # unreachable
    for _ in range(20):
        env.step(torch.zeros(4, 12))
    assert env.yaw_range_fraction == 0.3 and env.lin_range_fraction == 0.3


def test_loco_curriculum_ignores_episodes_shorter_than_the_minimum():
    env = _env(start_fraction=0.3, cooldown_s=0.0, threshold=0.0, min_episode_fraction=1.5)  # none is long enough
    for _ in range(20):
        env.step(torch.zeros(4, 12))
    assert env.yaw_range_fraction == 0.3 and env.lin_range_fraction == 0.3
