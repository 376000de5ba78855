"""Shield task: observations, collisions and terminations in both fidelities, pre-training in kinematic
fidelity resumed in physics, and the errors of bad input."""

import json
import subprocess
import sys

import onnx
import pytest
import torch

from reasan.errors import ReasanError
from reasan.paths import MODELS_DIR
from reasan.policies.agent import RayAgentCfg
from reasan.tasks.registry import get_task
from reasan.tasks.shield import ShieldEnv, ShieldEnvCfg
from reasan.train.runner import Trainer


def cfg(fidelity="kinematic", n=4, **kw):
    c = ShieldEnvCfg(num_envs=n, fidelity=fidelity, backend="cpu", sim_device="cpu", **kw)
    c.scene.bank_size = 8
    return c


def clear_and_place_box(env, x_m=1.0):
    """Every world: no obstacles but one 0.4 m box x_m ahead of a robot facing +x."""
    lay = env.layout
    lay.kind[:] = -1
    lay.kind[:, 0] = 1
    lay.center_xy_m[:, 0] = torch.tensor([x_m, 0.0])
    lay.half_extent_m[:, 0] = 0.2
    lay.yaw_rad[:, 0] = 0.0
    lay.height_m[:, 0] = 1.0
    env.body.write_obstacles(torch.arange(env.num_envs), lay)


def test_observation_groups_and_free_space_rays():
    env = ShieldEnv(cfg())
    obs = env.get_observations()
    assert {k: v.shape[-1] for k, v in obs.items()} == {"proprio": 12, "rays": 180, "priv": 6, "critic_rays": 540}
    env.layout.kind[:] = -1
    env._cast()
    assert torch.all(env.ray_obs(noise=False) == 1.0) and torch.all(env._observations()["critic_rays"] == 1.0)


def test_kinematic_robot_walking_into_a_box_collides_and_terminates():
    env = ShieldEnv(cfg())
    clear_and_place_box(env)
    env.body.sim.yaw_rad[:] = 0.0
    env.body._refresh()
    env._cast()
    assert float(env.ray_dist_m[0, 90]) == pytest.approx(0.8, abs=1e-4)  # ray 90 looks forward
    ended = torch.zeros(env.num_envs, dtype=torch.bool)
    for _ in range(150):
        _, reward, dones, extras = env.step(torch.tensor([[2.5, 0.0, 0.0]]).expand(env.num_envs, 3))
        if bool(dones.any()):
            assert float(extras["log"]["/termination/collision"]) > 0.0
            assert float(reward[dones].max()) < -1.0  # the collision penalty
            ended |= dones
            break
    assert bool(ended.any())


def test_physics_fidelity_steps_among_mocap_obstacles():
    env = ShieldEnv(cfg("physics", n=2, stage=2))
    slots = env.body.pool.mocap_index[: env.layout.max_obstacles]
    active = env.layout.active[0]
    mocap_xy = env.body.sim.mocap_pos[0, slots, :2].float()
    assert torch.allclose(mocap_xy[active], env.layout.center_xy_m[0][active], atol=1e-5)
    for _ in range(5):
        obs, reward, dones, _ = env.step(torch.zeros(2, 3))
    assert all(torch.isfinite(v).all() for v in obs.values()) and torch.isfinite(reward).all()
    # the moving obstacles' mocap bodies follow the motion
    dyn = env.body.pool.mocap_index[env.dynamic_slots]
    assert torch.allclose(env.body.sim.mocap_pos[:, dyn, :2].float(), env.motion.pos, atol=1e-5)


def test_kinematic_pretraining_resumes_in_physics(tmp_path):
    task = get_task("shield")
    agent = RayAgentCfg(num_steps_per_env=4, save_interval=1000)
    agent.ppo.num_mini_batches = 2
    agent.ppo.num_learning_epochs = 1
    kin = cfg()
    path = Trainer(task, kin, agent, task.make_env(kin), tmp_path / "kin").train(1, verbose=False)
    phys = cfg("physics", n=2)
    trainer = Trainer(task, phys, agent, task.make_env(phys), tmp_path / "phys", resume=path)
    assert trainer.start_iteration == 1


def test_bad_config_and_mismatched_loco(tmp_path):
    with pytest.raises(ReasanError, match="fidelity"):
        ShieldEnv(cfg("fast"))
    with pytest.raises(ReasanError, match="stage 1 only"):
        ShieldEnv(cfg(variant="stat", stage=2))
    model = onnx.load(str(MODELS_DIR / "loco" / "policy.onnx"))
    for prop in model.metadata_props:
        if prop.key == "reasan":
            meta = json.loads(prop.value)
            meta["joint_names"] = list(reversed(meta["joint_names"]))
            prop.value = json.dumps(meta)
    onnx.save(model, str(tmp_path / "policy.onnx"))
    with pytest.raises(ReasanError, match="has joint_names entry 0 'RR_calf_joint'"):  # before the sim is built
        ShieldEnv(cfg("physics", loco_model=str(tmp_path)))


def test_distillation_scene_starts_at_every_level_and_keeps_them():
    cfg = get_task("shield-distill").env_cfg()
    cfg.num_envs = 64
    env = ShieldEnv(cfg)
    levels = env.levels.clone()
    assert cfg.expert_obs and len(set(levels.tolist())) >= 5  # all levels from the start, not 0
    assert "expert" in env.get_observations().keys()
    env.episode_length_buf[:] = 10  # episodes that end after 0.2 s are not demoted in distillation
    env._update_levels(torch.arange(64))
    assert torch.equal(env.levels, levels)


def test_maze_tiles_put_the_robot_in_a_corridor_among_long_walls():
    from reasan.scene.layouts import maze_tiles
    from reasan.tasks.shield import ShieldSceneCfg, static_bank

    bank = static_bank(ShieldSceneCfg(bank_size=10, maze_fraction=0.3), seed=0)
    assert bank.num_worlds == 10 and bank.max_obstacles == ShieldSceneCfg().max_static
    mazes = maze_tiles(3, seed=1, max_static=bank.max_obstacles)
    assert torch.equal(bank.kind[-3:], mazes.kind) and torch.equal(bank.center_xy_m[-3:], mazes.center_xy_m)
    # the spawn (origin) is the middle cell's centre: 1.75 / 2 m from each wall's centre line
    gap = bank.signed_distance(torch.zeros(10, 1, 2))[:, 0]
    assert torch.allclose(gap[-3:], torch.full((3,), 0.875 - 0.075))
    assert bool((mazes.half_extent_m.amax(dim=(1, 2)) >= 1.75).all())  # merged runs: walls, not pillars
    bad = cfg()
    bad.scene.maze_fraction = 1.5
    with pytest.raises(ReasanError, match="maze_fraction"):
        ShieldEnv(bad)
    with pytest.raises(ValueError, match="odd rows"):
        maze_tiles(1, seed=0, rows=4)


def test_kinematic_fidelity_runs_without_warp():
    # A machine without warp still trains the shield and nav kinematically: their rays come from the torch fan.
    code = ("import sys, torch; sys.modules['warp'] = sys.modules['mujoco_warp'] = None\n"
            "from reasan.tasks.shield import ShieldEnv, ShieldEnvCfg\n"
            "c = ShieldEnvCfg(num_envs=2, fidelity='kinematic', backend='cpu', sim_device='cpu'); c.scene.bank_size = 4\n"
            "env = ShieldEnv(c); obs, *_ = env.step(torch.zeros(2, 3))\n"
            "assert obs['rays'].shape == (2, 180) and bool(torch.isfinite(obs['rays']).all())\n"
            "from reasan.raycast.fan import cast_fan\n"
            "try:\n    cast_fan(*[None] * 8)\nexcept Exception as err:\n    print(type(err).__name__, err)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "ReasanError" in out.stdout and "pip install warp-lang" in out.stdout
