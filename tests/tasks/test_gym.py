"""Every registered task as a gymnasium vector env: ids, spaces, numpy data, same-step autoreset, terminations vs
truncations, seeding, flat observations with RecordEpisodeStatistics, and the errors for bad ids and input.

gymnasium 1.4 has no checker for vector envs (``gymnasium.utils.env_checker.check_env`` takes a single Env), so
the checks are spelled out here.
"""

from __future__ import annotations

import subprocess
import sys

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.wrappers.vector import RecordEpisodeStatistics

import reasan.gym
from reasan.experts.teacher import EXPERT_GROUP
from reasan.train.runner import PRIVILEGED_ONLY_GROUPS
from reasan.errors import ReasanError
from reasan.robots.go2 import go2
from reasan.tasks.registry import TASKS
from reasan.tasks.shield import ShieldEnvCfg

NUM_ENVS = 4
EPISODE_STEPS = 5
SMALL = dict(backend="cpu", sim_device="cpu", num_threads=1, episode_length_s=EPISODE_STEPS * go2.POLICY_DT_S)
SMALL_SCENES = {"shield": ["scene.bank_size=2"], "shield-stage2": ["scene.bank_size=2"],
                "shield-distill": ["scene.bank_size=2"],
                "nav": ["scene.scatter_bank_size=2", "scene.maze_bank_size=2"],
                "nav-distill": ["scene.scatter_bank_size=2", "scene.maze_bank_size=2"]}
OBS_SIZES = {"loco": {"actor": 45, "critic": 88},
             "shield": {"proprio": 12, "rays": 180, "priv": 6, "critic_rays": 540},
             "nav": {"proprio": 11, "rays": 180, "priv": 5, "critic_rays": 540}}


def make(env_id: str = "reasan/Loco-Go2-v0", **kw) -> VectorEnv:
    task = reasan.gym.GYM_IDS.get(env_id.rsplit(":", 1)[-1], "loco")
    return gymnasium.make_vec(env_id, num_envs=NUM_ENVS, overrides=SMALL_SCENES.get(task, []), **(SMALL | kw))


def test_every_task_has_a_registered_id():
    assert list(reasan.gym.GYM_IDS.values()) == list(TASKS)
    assert {"reasan/Loco-Go2-v0", "reasan/Loco-Stage2-Go2-v0", "reasan/Shield-Go2-v0", "reasan/Shield-Stage2-Go2-v0",
            "reasan/Nav-Go2-v0"} <= set(reasan.gym.GYM_IDS)
    for env_id in reasan.gym.GYM_IDS:
        assert gymnasium.spec(env_id).vector_entry_point == reasan.gym.VECTOR_ENTRY_POINT


@pytest.mark.parametrize("env_id", list(reasan.gym.GYM_IDS))
def test_random_actions_through_autoresets(env_id):
    envs = make(env_id)
    assert isinstance(envs, VectorEnv) and envs.num_envs == NUM_ENVS
    assert envs.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    task = TASKS[reasan.gym.GYM_IDS[env_id]]
    sizes = dict(OBS_SIZES[task.family])
    single, batched = envs.single_observation_space, envs.observation_space
    if getattr(task.env_cfg(), "expert_obs", False):  # a distillation task adds its teachers' privileged groups
        sizes.update({g: int(single[g].shape[0]) for g in PRIVILEGED_ONLY_GROUPS if g in single.spaces})
        assert sizes.get(EXPERT_GROUP, 0) > 0
    assert isinstance(single, gymnasium.spaces.Dict) and list(single) == list(sizes)
    for group, size in sizes.items():
        assert single[group].shape == (size,) and single[group].dtype == np.float32
        assert batched[group].shape == (NUM_ENVS, size)
    num_actions = 12 if env_id.startswith("reasan/Loco") else 3
    assert envs.single_action_space.shape == (num_actions,) and envs.single_action_space.dtype == np.float32
    assert envs.action_space.shape == (NUM_ENVS, num_actions)

    obs, infos = envs.reset(seed=0)
    assert batched.contains(obs) and infos == {}
    envs.action_space.seed(0)
    steps = np.zeros(NUM_ENVS, dtype=int)  # in the running episode
    resets = 0
    for _ in range(2 * EPISODE_STEPS + 2):
        obs, reward, terminated, truncated, infos = envs.step(envs.action_space.sample())
        steps += 1
        assert batched.contains(obs)
        assert reward.shape == (NUM_ENVS,) and reward.dtype == np.float64 and np.isfinite(reward).all()
        for flags in (terminated, truncated):
            assert flags.shape == (NUM_ENVS,) and flags.dtype == np.bool_
        done = terminated | truncated
        np.testing.assert_array_equal(truncated, ~terminated & (steps == EPISODE_STEPS))
        if done.any():
            np.testing.assert_array_equal(infos["_final_obs"], done)
            for i in range(NUM_ENVS):
                assert (infos["final_obs"][i] is None) != done[i]
                if done[i]:
                    assert single.contains(infos["final_obs"][i])
            assert any(key.startswith("/episode_reward/") for key in infos["log"])
            np.testing.assert_array_equal(envs.unwrapped.task.episode_length_buf.numpy()[done], 0)  # reset in step
            resets += int(done.sum())
        else:
            assert "final_obs" not in infos
        steps[done] = 0
    assert resets >= 2 * NUM_ENVS
    envs.close()


def test_failures_are_terminations_not_truncations():
    envs = make(min_upright_gravity_z=2.0)  # every pose counts as tipped over
    obs, _ = envs.reset(seed=0)
    _, _, terminated, truncated, infos = envs.step(np.zeros(envs.action_space.shape, dtype=np.float32))
    assert terminated.all() and not truncated.any()
    assert infos["log"]["/termination/tilt"] == 1.0
    assert infos["_final_obs"].all() and all(envs.single_observation_space.contains(o) for o in infos["final_obs"])
    envs.close()


def test_reset_seed_reproduces_the_episode_starts():
    envs = make()
    first, _ = envs.reset(seed=5)
    envs.step(envs.action_space.sample())
    again, _ = envs.reset(seed=5)
    other, _ = envs.reset(seed=6)
    for group in first:
        np.testing.assert_array_equal(first[group], again[group])
    assert any(not np.array_equal(first[group], other[group]) for group in first)
    envs.close()


@pytest.mark.parametrize("env_id, groups, size", [("reasan.gym:reasan/Loco-Go2-v0", "actor", 45),
                                                   ("reasan/Shield-Go2-v0", ["proprio", "rays"], 192)])
def test_policy_input_as_one_box_with_episode_statistics(env_id, groups, size):
    """obs_groups flattens the policy's groups (gymnasium 1.4's vector observation wrappers refuse same-step
    autoreset); RecordEpisodeStatistics counts per-env episodes; the module:id form imports reasan.gym itself."""
    envs = RecordEpisodeStatistics(make(env_id, obs_groups=groups))
    assert envs.single_observation_space == gymnasium.spaces.Box(-np.inf, np.inf, (size,), np.float32)
    envs.reset(seed=0)
    for _ in range(EPISODE_STEPS):
        obs, _, terminated, truncated, infos = envs.step(envs.action_space.sample())
    assert obs.shape == (NUM_ENVS, size) and obs.dtype == np.float32
    if not terminated.any():
        assert truncated.all()
        np.testing.assert_array_equal(infos["episode"]["l"], EPISODE_STEPS)
    assert all(final.shape == (size,) for final in infos["final_obs"])
    envs.close()


def test_unknown_id_lists_the_reasan_ids():
    with pytest.raises(ReasanError, match="unknown gymnasium id 'reasan/Lcoo-Go2-v0'; reasan ids: "
                                          + ", ".join(reasan.gym.GYM_IDS)):
        reasan.gym.make_vec("reasan/Lcoo-Go2-v0", num_envs=NUM_ENVS)
    with pytest.raises(gymnasium.error.NameNotFound, match="Did you mean: `Loco-Go2`"):
        gymnasium.make_vec("reasan/Lcoo-Go2-v0", num_envs=NUM_ENVS)


def test_bad_input_names_the_fix():
    with pytest.raises(ReasanError, match="unknown config field 'episode_length' .*closest: episode_length_s"):
        make(episode_length=1.0)
    with pytest.raises(ReasanError, match=r"obs_groups \['policy'\]: choose from actor, critic"):
        make(obs_groups=["policy"])
    with pytest.raises(ReasanError, match="cfg is a ShieldEnvCfg; task 'loco' takes a LocoEnvCfg"):
        make(cfg=ShieldEnvCfg())
    with pytest.raises(ReasanError, match="num_envs must be at least 1"):
        reasan.gym.make_vec("reasan/Loco-Go2-v0", num_envs=0)
    envs = reasan.gym.make_vec("reasan/Loco-Go2-v0", num_envs=2, **SMALL)
    envs.reset()
    with pytest.raises(ReasanError, match=r"actions have shape \(4, 12\); expected \(2, 12\)"):
        envs.step(np.zeros((4, 12)))
    with pytest.raises(ReasanError, match="reset options"):
        envs.reset(options={"reset_mask": np.ones(2, dtype=bool)})
    envs.close()
    with pytest.raises(ReasanError, match="closed"):
        envs.step(np.zeros((2, 12)))


def test_registering_imports_no_torch_and_reasan_no_gymnasium():
    code = ("import sys, reasan; assert 'gymnasium' not in sys.modules\n"
            "import reasan.gym; assert 'torch' not in sys.modules and 'mujoco' not in sys.modules")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
