"""The frozen lower module: per-world LSTM state reset, command clamp, family check."""

import pytest
import torch

from reasan.errors import ReasanError
from reasan.interface import LOCO_COMMAND_LIMITS
from reasan.policies.frozen import clamp_loco_command, load_frozen
from reasan.tasks.loco_cfg import CommandCfg


def test_clamp_to_loco_limits():
    cmd = torch.tensor([[3.0, -2.0, 0.5], [-1.0, 0.2, -4.0], [-2.5, 0.0, 0.0], [-0.7, 0.0, 0.0]])
    out = clamp_loco_command(cmd)
    assert torch.equal(out, torch.tensor([[2.5, -1.5, 0.5], [-1.0, 0.2, -3.0], [-1.0, 0.0, 0.0], [-0.7, 0.0, 0.0]]))
    assert LOCO_COMMAND_LIMITS == (2.5, 1.5, 3.0)


def test_clamp_is_the_loco_training_range():
    """Backward commands are clamped to what the loco was trained on; the other bounds are the release's."""
    c = CommandCfg()
    low, high = clamp_loco_command(torch.tensor([[-9.0, -9.0, -9.0], [9.0, 9.0, 9.0]]))
    assert low.tolist() == [c.lin_vel_x_range_m_s[0], c.lin_vel_y_range_m_s[0], c.ang_vel_z_range_rad_s[0]]
    assert high.tolist() == [c.lin_vel_x_range_m_s[1], c.lin_vel_y_range_m_s[1], c.ang_vel_z_range_rad_s[1]]


def test_frozen_loco_resets_only_the_worlds_that_reset(checkpoint_path):
    policy = load_frozen(checkpoint_path, "loco", num_envs=3)
    obs = torch.randn(3, 45)
    for _ in range(3):
        policy.act(obs)
    before = policy.h.clone()
    policy.reset(torch.tensor([False, True, False]))
    assert torch.equal(policy.h[:, 0], before[:, 0]) and torch.equal(policy.h[:, 2], before[:, 2])
    assert float(policy.h[:, 1].abs().max()) == 0.0
    fresh = load_frozen(checkpoint_path, "loco", num_envs=3)
    assert torch.allclose(policy.act(obs)[1], fresh.act(obs)[1], atol=1e-6), "a reset world acts like a new one"


def test_frozen_wrong_family(checkpoint_path):
    with pytest.raises(ReasanError, match="is a 'loco' model; the nav task's frozen shield needs a 'shield' model"):
        load_frozen(checkpoint_path, "shield", num_envs=1, slot="the nav task's frozen shield")
