"""loco-rough: the loco MDP on terrain tiles: same observations, spawns on tiles, the terrain curriculum."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from reasan.cli import train as train_cli
from reasan.robots.go2 import go2
from reasan.scene.terrain import TerrainCfg
from reasan.interface import LOCO_OBS_DIM
from reasan.tasks.loco import CRITIC_OBS_DIM
from reasan.tasks.loco_rough import LocoRoughEnv, LocoRoughEnvCfg, spread_levels
from reasan.tasks.registry import get_task

SMALL_TERRAIN = TerrainCfg(kind="rough", tile_size_m=4.0, num_rows=10, num_cols=3)


def make_env(num_envs: int = 4, clean: bool = True, **cfg_fields) -> LocoRoughEnv:
    cfg_fields = {"terrain": dataclasses.replace(SMALL_TERRAIN)} | cfg_fields
    cfg = LocoRoughEnvCfg(num_envs=num_envs, backend="cpu", num_threads=1, **cfg_fields)
    cfg.domain_rand.enabled = not clean
    cfg.noise.enabled = not clean
    return LocoRoughEnv(cfg)


def on_tile_centre(env: LocoRoughEnv, env_ids: torch.Tensor) -> None:
    """These robots stand where they spawned: at a tile centre of their level's row, 0.40 m over its ground."""
    rows = env.terrain_rows(env.levels[env_ids])
    centres = torch.as_tensor(env.field.tile_centers_xy_m, dtype=torch.float32)[rows]  # (k, cols, 2)
    col = (centres - env.base_pos_w[env_ids, None, :2]).norm(dim=-1).argmin(dim=1)
    torch.testing.assert_close(env.base_pos_w[env_ids, :2], centres[torch.arange(len(rows)), col], atol=1e-5, rtol=0)
    ground = torch.as_tensor(env.field.spawn_height_m, dtype=torch.float32)[rows, col]
    torch.testing.assert_close(env.base_pos_w[env_ids, 2], ground + go2.BASE_INIT_HEIGHT_M, atol=1e-5, rtol=0)


def test_loco_rough_is_a_loco_task_with_the_same_observations():
    spec = get_task("loco-rough")
    assert spec.family == get_task("loco").family  # a flat loco checkpoint resumes here
    env = make_env(4, clean=False)
    obs = env.get_observations()
    assert obs["actor"].shape == (4, LOCO_OBS_DIM) and obs["critic"].shape == (4, CRITIC_OBS_DIM)
    g = torch.Generator().manual_seed(0)
    for _ in range(10):
        obs, reward, _, _ = env.step(0.3 * torch.randn(4, go2.NUM_JOINTS, generator=g))
        assert torch.isfinite(obs["actor"]).all() and torch.isfinite(reward).all()


def test_every_robot_spawns_on_a_tile_of_its_row():
    env = make_env(6)
    assert env.levels.eq(0).all()  # the curriculum starts on the easiest row
    on_tile_centre(env, torch.arange(6))


def test_curriculum_promotes_far_walkers_and_demotes_short_walkers_and_fallen():
    env = make_env(4)
    env.levels[:] = 3
    env.reset()  # everyone walked 0 m: one level down, respawned on row 2
    assert env.levels.tolist() == [2, 2, 2, 2]
    on_tile_centre(env, torch.arange(4))
    qpos = env.sim.qpos
    walked_m = torch.tensor([5.0, 0.2, 5.0, 2.0], dtype=qpos.dtype)  # > 4 m promotes, < 1 m demotes
    qpos[:, 0] += walked_m
    qpos[2, 3:7] = torch.tensor([0.0, 1.0, 0.0, 0.0], dtype=qpos.dtype)  # robot 2 upside down: it falls now
    obs, _, dones, extras = env.step(torch.zeros(4, go2.NUM_JOINTS))
    assert dones.tolist() == [False, False, True, False] and not extras["time_outs"][2]
    assert env.levels[2] == 1, "a fall demotes even after walking 5 m"
    env.reset()
    assert env.levels.tolist() == [3, 1, 0, 2]
    on_tile_centre(env, torch.arange(4))


def test_top_level_walkers_go_to_a_random_row():
    env = make_env(32)
    env.levels[:] = 9
    env.sim.qpos[:, 0] += 5.0
    env.drive(torch.zeros(32, go2.NUM_JOINTS))  # refresh the base positions the reset reads
    env.reset()
    assert env.levels.unique().numel() > 3  # beyond the top: uniform over the rows
    on_tile_centre(env, torch.arange(32))


def test_held_levels_spread_over_the_rows_and_stay():
    env = make_env(10, terrain_curriculum=False)
    assert env.levels.tolist() == list(range(10))
    env.sim.qpos[:, 0] += 5.0
    env.drive(torch.zeros(10, go2.NUM_JOINTS))
    env.reset()
    assert env.levels.tolist() == list(range(10))


def test_spread_levels_centres_each_env_in_its_share():
    assert spread_levels(torch.arange(1), 1, 10).tolist() == [5]
    assert spread_levels(torch.arange(4), 4, 10).tolist() == [1, 3, 6, 8]
    levels = spread_levels(torch.arange(100), 100, 10)
    assert torch.bincount(levels).tolist() == [10] * 10


def test_levels_of_a_flat_checkpoint_restart_at_the_easiest_row():
    env = make_env(4)
    flat_state = {"levels": torch.tensor([9, 9, 5, 5]), "gait_terms_on": True, "lin_range_fraction": 0.8,
                  "yaw_range_fraction": 0.6}
    env.load_state_dict(flat_state)
    assert env.levels.eq(0).all() and env.gait_terms_on and env.lin_range_fraction == 0.8
    env.load_state_dict(dict(flat_state, terrain_kind="rough"))
    assert env.levels.tolist() == [9, 9, 5, 5]
    assert env.state_dict()["terrain_kind"] == "rough"


def test_bad_terrain_on_the_command_line_is_one_line(cli_error):
    msg = cli_error(train_cli.main, ["loco-rough", "--set", "env.terrain.tile_size_m=-8.0", "--device", "cpu"])
    assert "env.terrain.tile_size_m=-8.0 must be positive" in msg
    msg = cli_error(train_cli.main, ["loco-rough", "--set", "env.terrain.roughness_m=(0.01, 0.3)", "--device", "cpu"])
    assert "env.terrain.roughness_m=(0.01, 0.3) is out of range" in msg and "<= 0.1 m" in msg


def test_flat_terrain_kind_walks_the_plain_floor():
    env = make_env(2, terrain=TerrainCfg(kind="flat", tile_size_m=4.0, num_rows=2, num_cols=2))
    assert env.sim.model.nhfield == 0
    assert env.base_pos_w[:, 2].tolist() == pytest.approx([go2.BASE_INIT_HEIGHT_M] * 2, abs=1e-6)
    assert all(math.isfinite(v) for v in env.base_pos_w.flatten().tolist())


def test_a_flat_loco_run_fine_tunes_on_rough_ground(trained_run, tmp_path, capsys):
    from reasan.train.checkpoint import latest_checkpoint, load_checkpoint

    flat = load_checkpoint(latest_checkpoint(trained_run))
    run = tmp_path / "rough"
    train_cli.main(["loco-rough", "--resume", str(trained_run), "--run-dir", str(run), "--num-envs", "16",
                    "--max-iterations", "1", "--device", "cpu", "--set", "env.num_threads=1",
                    "--set", "env.terrain.num_cols=2"])
    assert f"at iteration {flat['iter'] + 1}" in capsys.readouterr().out
    rough = load_checkpoint(latest_checkpoint(run))
    assert rough["iter"] == flat["iter"] + 1
    assert rough["infos"]["task"] == "loco-rough" and rough["infos"]["env_state"]["terrain_kind"] == "rough"
    assert rough["infos"]["obs_dims"] == flat["infos"]["obs_dims"]
    assert rough["infos"]["env_cfg"]["terrain"]["num_cols"] == 2
