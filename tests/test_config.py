"""Dotted-key overrides with type coercion and closest-key errors; dict round trips."""

from __future__ import annotations

import pytest

from reasan import config
from reasan.cli.train import TrainCfg
from reasan.errors import ReasanError
from reasan.policies.agent import AgentCfg
from reasan.tasks.loco_cfg import LocoEnvCfg


def test_nested_values_with_coercion():
    cfg = LocoEnvCfg()
    config.apply_overrides(cfg, [
        "rewards.alive=1",                          # int literal into a float field
        "num_envs=8",
        "commands.lin_vel_x_range_m_s=(-0.5, 1)",   # tuple of floats, ints coerced
        "domain_rand.enabled=false",
        "noise.joint_vel=0.5",
        "backend=cpu",
        "rewards.termination=-1e2",
    ])
    assert cfg.rewards.alive == 1.0 and isinstance(cfg.rewards.alive, float)
    assert cfg.num_envs == 8 and isinstance(cfg.num_envs, int)
    assert cfg.commands.lin_vel_x_range_m_s == (-0.5, 1.0)
    assert isinstance(cfg.commands.lin_vel_x_range_m_s, tuple)
    assert all(isinstance(v, float) for v in cfg.commands.lin_vel_x_range_m_s)
    assert cfg.domain_rand.enabled is False
    assert cfg.noise.joint_vel == 0.5
    assert cfg.backend == "cpu"
    assert cfg.rewards.termination == -100.0
    # untouched siblings keep their defaults
    assert cfg.rewards.trot == 1.0 and cfg.commands.lin_vel_y_range_m_s == (-1.5, 1.5)


def test_list_value_into_tuple_and_root_prefix():
    cfg = LocoEnvCfg()
    config.apply_overrides(cfg, ["env.commands.keep_prob=[1, 1, 0.5]"], root_name="env")
    assert cfg.commands.keep_prob == (1.0, 1.0, 0.5)


def test_train_cfg_keys():
    cfg = TrainCfg(env=LocoEnvCfg(), agent=AgentCfg())
    config.apply_overrides(cfg, ["env.rewards.alive=0.5", "agent.ppo.learning_rate=5e-4", "agent.num_steps_per_env=12"])
    assert cfg.env.rewards.alive == 0.5
    assert cfg.agent.ppo.learning_rate == 5e-4
    assert cfg.agent.num_steps_per_env == 12
    keys = config.flat_keys(cfg)
    assert "env.rewards.track_lin_vel_xy_exp" in keys and "agent.model.rnn_hidden_dim" in keys
    assert "env.rewards" not in keys  # leaves only


def test_unknown_key_names_closest():
    cfg = LocoEnvCfg()
    with pytest.raises(ReasanError) as err:
        config.apply_overrides(cfg, ["rewards.trak_lin_vel_xy_exp=1.0"])
    msg = str(err.value)
    assert "unknown config key 'rewards.trak_lin_vel_xy_exp'" in msg
    assert "closest: rewards.track_lin_vel_xy_exp" in msg
    assert "\n" not in msg


def test_unknown_key_without_neighbours_points_to_list_keys():
    with pytest.raises(ReasanError, match="--list-keys"):
        config.apply_overrides(LocoEnvCfg(), ["zzzzzzzzzzzzzz=1"])


def test_malformed_item_raises():
    with pytest.raises(ReasanError, match="expected key=value"):
        config.apply_overrides(LocoEnvCfg(), ["rewards.alive"])


@pytest.mark.parametrize("item, words", [
    ("num_envs=abc", "cannot parse"),
    ("num_envs=1.5", "expected int, got float"),
    ("domain_rand.enabled=maybe", "expected true or false"),
    ("commands.lin_vel_x_range_m_s=(1, 2, 3)", "expected 2 values, got 3"),
    ("rewards.alive=True", "expected float, got bool"),
])
def test_bad_values_raise(item, words):
    cfg = LocoEnvCfg()
    with pytest.raises(ReasanError, match=words.replace("(", r"\(")):
        config.apply_overrides(cfg, [item])
    assert cfg == LocoEnvCfg()  # nothing half-applied


def test_an_empty_tuple_default_takes_numbers_of_any_length():
    from reasan.experts.distill import NavDistillAgentCfg

    cfg = NavDistillAgentCfg()
    config.apply_overrides(cfg, ["action_loss_weights=(1, 1, 0.25)"])
    assert cfg.action_loss_weights == (1.0, 1.0, 0.25)
    with pytest.raises(ReasanError, match="expected numbers"):
        config.apply_overrides(NavDistillAgentCfg(), ["action_loss_weights=('a', 1)"])
    assert config.from_dict(NavDistillAgentCfg, config.to_dict(cfg)).action_loss_weights == (1.0, 1.0, 0.25)


def test_dict_round_trip():
    cfg = LocoEnvCfg()
    config.apply_overrides(cfg, ["rewards.alive=0.7", "commands.resample_interval_s=(2, 3)"])
    data = config.to_dict(cfg)
    assert data["rewards"]["alive"] == 0.7
    back = config.from_dict(LocoEnvCfg, data)
    assert back == cfg
    assert isinstance(back.commands.resample_interval_s, tuple)
    agent = config.from_dict(AgentCfg, config.to_dict(AgentCfg()))
    assert agent == AgentCfg()


def test_from_dict_unknown_key_raises():
    data = config.to_dict(LocoEnvCfg())
    data["rewards"]["no_such_term"] = 1.0
    with pytest.raises(ReasanError, match="no_such_term"):
        config.from_dict(LocoEnvCfg, data)
