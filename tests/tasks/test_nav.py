"""Navigation task over a tiny random-weight frozen shield: observations, goal frame, goal rewards, maze
guidance, hand-set unreachable goals, one PPO iteration (kinematic), a physics step, shield lineage."""

import math
import warnings

import pytest
import torch

from reasan.deploy.metadata import nav_metadata
from reasan.errors import ReasanError
from reasan.policies.agent import RayAgentCfg
from reasan.tasks.nav import MAZE, SCATTER, NavEnv, NavEnvCfg
from reasan.tasks.shielded_body import ShieldLineageWarning, shield_loco_mismatch
from reasan.tasks.registry import get_task
from reasan.train.runner import Trainer

def train_agent(tiny_agent):
    """The tiny nav agent, cut to one short PPO epoch."""
    agent = tiny_agent("nav")
    agent.num_steps_per_env, agent.save_interval = 4, 1000
    agent.ppo.num_mini_batches = 2
    agent.ppo.num_learning_epochs = 1
    return agent


def save_shield(tiny_policy, path, loco_model="models/loco", seed=0):
    """A shield policy.pt (as reasan-export writes it) with random weights of a tiny agent."""
    return tiny_policy(path, "shield", {"loco_model": str(loco_model)}, seed=seed, iteration=0)


@pytest.fixture(scope="module")
def shield(tmp_path_factory, tiny_policy):
    return save_shield(tiny_policy, tmp_path_factory.mktemp("shield") / "policy.pt")


def nav_cfg(shield, fidelity="kinematic", n=4, **kw):
    c = NavEnvCfg(num_envs=n, fidelity=fidelity, backend="cpu", sim_device="cpu", num_threads=1,
                  shield_model=str(shield), **kw)
    c.scene.scatter_bank_size = c.scene.maze_bank_size = 2
    c.scene.pairs_per_layout = 2
    return c


@pytest.fixture(scope="module")
def env(shield):
    return NavEnv(nav_cfg(shield))


def test_observation_sizes_and_shield_wiring(env):
    obs = env.reset()
    assert {k: v.shape[-1] for k, v in obs.items()} == {"proprio": 11, "priv": 5, "rays": 180, "critic_rays": 540}
    assert env.env_type.tolist() == [SCATTER, SCATTER, MAZE, MAZE]
    assert env.body.rays is obs["rays"]  # the shield sees the nav policy's noisy rays
    spec = get_task("nav")
    assert spec.family == "nav" and isinstance(spec.agent_cfg(), RayAgentCfg)
    for _ in range(3):
        obs, reward, _, _ = env.step(torch.tensor([[1.0, 0.0, 0.5]]).expand(4, 3))
    assert torch.isfinite(reward).all() and all(torch.isfinite(v).all() for v in obs.values())
    assert torch.equal(obs["proprio"][:, 8:11], env.actions)
    h = env.body.shield.h
    assert bool(h[:, 0].abs().sum() > 0)
    env.body.reset(torch.tensor([0]), torch.zeros(1))  # the shield's LSTM resets per world
    assert bool((h[:, 0] == 0).all()) and bool(h[:, 1].abs().sum() > 0)


def test_goal_observation_rotates_with_yaw(env):
    env.reset()
    sim = env.body.sim
    sim.pos_xy_w[:] = 0.0
    env.goal_w[:] = torch.tensor([2.0, 1.0])
    for yaw, expect in ((0.0, (2.0, 1.0)), (math.pi / 2, (1.0, -2.0)), (math.pi, (-2.0, -1.0))):
        sim.yaw_rad[:] = yaw
        env.body._refresh()
        goal = env._observations()["proprio"][:, 6:8]
        assert torch.allclose(goal, torch.tensor(expect).expand(4, 2), atol=1e-5)


def test_goal_rewards_fire_next_to_the_goal(env):
    env.reset()
    sim = env.body.sim
    env.layout.kind[:] = -1  # nothing to bump into (the goal jitter may put it near a wall)
    before = env.dist.clone()
    sim.pos_xy_w[:] = env.goal_w + torch.tensor([0.1, 0.0])  # teleport next to the goal
    sim.vel_b[:] = 0.0
    _, _, dones, _ = env.step(torch.zeros(4, 3))
    assert not bool(dones.any())
    terms = {k: v for k, (_, v) in env._reward_terms().items()}
    assert bool((env.dist < 0.5).all())
    assert torch.allclose(terms["progress"], (before - env.dist).clamp(min=0)) and bool((terms["progress"] > 1).all())
    for name in ("close_to_goal_1", "close_to_goal_2", "close_to_goal_3"):
        assert bool((terms[name] > 0.9).all())  # x (t_left / T)^2, one step into 15 s
    assert bool((terms["stay_at_goal"] > 0).all()) and bool((terms["follow_guide"] == 1).all())
    assert bool((terms["forward_vel"] == 0).all()) and bool((terms["time_spent"] == 0).all())


def test_guidance_follows_a_maze_path(env):
    env.reset()
    bank = env.banks[MAZE]
    for w in (2, 3):
        ids = torch.tensor([w])
        entry = int(env.entry[w])
        p = torch.zeros(1, 2)  # the spawn (robot at its world origin)
        dist = int(bank.guidance.lookup_distance(env.entry[ids], p + env.spawn_xy[ids]))
        assert dist >= env.cfg.scene.maze_min_path_cells
        assert torch.allclose(env._observations()["priv"][w, 3:5], env.guidance_at(ids, p)[0])
        for step in range(dist):
            g = env.guidance_at(ids, p)
            assert float(g.abs().max()) == 1.0 and float(g.abs().sum()) == 1.0  # one unit axis move
            p = p + g * bank.guidance.cell_m
            # each move leads to the neighbouring cell one step closer (through an open edge)
            assert int(bank.guidance.lookup_distance(env.entry[ids], p + env.spawn_xy[ids])) == dist - step - 1
        assert float(env.guidance_at(ids, p).abs().sum()) == 0.0  # goal cell
        goal = bank.goal_xy[entry] - env.spawn_xy[w]
        assert torch.allclose(p[0], goal, atol=1e-4)
        assert float((env.goal_w[w] - goal).abs().max()) <= env.cfg.scene.goal_jitter_m + 1e-6


def test_unreachable_or_outside_goal_runs_to_timeout(shield):
    env = NavEnv(nav_cfg(shield, episode_length_s=0.1))  # 5 steps
    maze_wall = env.layout.center_xy_m[2, 0]  # inside a maze wall box: unreachable
    goals = torch.stack([torch.tensor([100.0, 100.0]), torch.tensor([-60.0, 5.0]), maze_wall, maze_wall])
    env.set_goals(goals)
    assert bool((env._observations()["priv"][:, 3:5] == 0).all())
    for i in range(5):
        obs, reward, dones, extras = env.step(torch.zeros(4, 3))
        assert torch.isfinite(reward).all() and all(torch.isfinite(v).all() for v in obs.values())
        if i < 4:
            assert not bool(dones.any())
    assert bool(dones.all()) and extras["log"]["/termination/time_out"] == 1.0
    assert bool(env.guidance_on.all()) and bool((env.dist < 15).all())  # new bank goals after the reset


def test_one_ppo_iteration_kinematic(shield, tmp_path, tiny_agent):
    task = get_task("nav")
    cfg = nav_cfg(shield, n=8)
    path = Trainer(task, cfg, train_agent(tiny_agent), task.make_env(cfg), tmp_path / "nav").train(1, verbose=False)
    ckpt = torch.load(path, weights_only=False)
    infos = ckpt["infos"]
    assert infos["family"] == "nav" and infos["obs_dims"] == {"proprio": 11, "rays": 180, "priv": 5, "critic_rays": 540}
    meta = nav_metadata(infos)
    assert set(meta["lower_modules"]) == {"shield", "loco"} and meta["lower_modules"]["shield"]["sha256"]


def test_physics_two_envs_step(shield):
    env = NavEnv(nav_cfg(shield, "physics", n=2))
    assert env.body.pool.num_slots == env.num_pool_static + 9
    for _ in range(3):
        obs, reward, _, _ = env.step(torch.tensor([[0.5, 0.0, 0.0]]).expand(2, 3))
    assert torch.isfinite(reward).all() and all(torch.isfinite(v).all() for v in obs.values())
    assert bool((env.body.base_pos_w[:, 2] > 0.2).all())


def test_shield_trained_against_other_loco_warns(tmp_path, shield, tiny_policy):
    other = tmp_path / "other_loco"
    other.mkdir()
    (other / "policy.pt").write_bytes(b"other weights")
    foreign = save_shield(tiny_policy, tmp_path / "shield_b" / "policy.pt", loco_model=other)
    message = shield_loco_mismatch(foreign, "models/loco")
    assert message and str(other) in message and "models/loco" in message
    assert shield_loco_mismatch(shield, "models/loco") is None
    with pytest.warns(ShieldLineageWarning, match="other_loco"):
        NavEnv(nav_cfg(foreign, n=2))
    with warnings.catch_warnings():
        warnings.simplefilter("error", ShieldLineageWarning)
        NavEnv(nav_cfg(shield, n=2))


def test_hold_episodes_put_the_goal_at_the_spawn_and_the_obstacles_through_it(shield):
    cfg = nav_cfg(shield)
    cfg.curriculum.hold_prob, cfg.curriculum.no_dynamic_prob, cfg.curriculum.fixed_level = 1.0, 0.0, 4
    env = NavEnv(cfg)
    env.reset()
    scatter = env.env_type == SCATTER
    assert bool((env.goal_w[scatter] == 0).all()) and not bool(env.guidance_on[scatter].any())
    assert bool((env.goal_w[~scatter].norm(dim=1) > 1.0).all()) and bool(env.guidance_on[~scatter].all())
    m = env.motion  # every leg of a Hold world's ping-pong obstacles crosses the spawn (the origin)
    active = torch.arange(m.pos.shape[1])[None, :] < env.num_dynamic[:, None]
    through = (m.start + m.target).norm(dim=-1) < 1e-5
    assert bool(through[scatter][active[scatter]].all()) and bool(active[scatter].any())


def test_a_hold_probability_outside_zero_to_one_is_refused(shield):
    cfg = nav_cfg(shield)
    cfg.curriculum.hold_prob = 1.5
    with pytest.raises(ReasanError, match="hold_prob"):
        NavEnv(cfg)
