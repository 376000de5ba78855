"""The map expert as the nav task's teacher and as a scenario system: the "expert" group agrees with the env's
guidance, a 2-iteration nav-distill run that nav resumes with PPO and reasan-export exports, one short episode of
"expert (map)" and of the expert without the shield, and the line for a scene without a map."""

import numpy as np
import pytest
import torch

from reasan.cli.export import main as export_main
from reasan.cli.train import main as train_main
from reasan.errors import ReasanError
from reasan.eval.scenarios import run_scenario
from reasan.eval.systems import EXPERT, EXPERT_CBF, EXPERT_DIRECT, EXPERT_PREDICTIVE, ScenarioCfg, make_systems
from reasan.experts.guidance import GuidanceExpertCfg
from reasan.experts.nav_expert import FAR_M, HEAD_DIM, GuidanceExpertModel, unpack
from reasan.paths import MODELS_DIR
from reasan.tasks.nav import MAZE, NavEnv, NavEnvCfg

SHIPPED = MODELS_DIR / "loco" / "policy.pt", MODELS_DIR / "shield" / "policy.pt"
TINY = ["agent.model.rnn_hidden_dim=16", "agent.model.hidden_dims=[32,16,8]", "agent.actor_rays.conv_channels=[2,2,2]",
        "agent.actor_rays.mlp_dims=[16,16]", "agent.actor_rays.out_dim=8", "agent.critic_rays.conv_channels=[2,2,2]",
        "agent.critic_rays.mlp_dims=[16,16]", "agent.critic_rays.out_dim=8", "agent.num_steps_per_env=4",
        "agent.ppo.num_mini_batches=2",
        "env.scene.scatter_bank_size=2", "env.scene.maze_bank_size=2", "env.scene.pairs_per_layout=2",
        "env.sim_device=cpu", "env.num_threads=1"]


@pytest.fixture(scope="module")
def shield(tmp_path_factory, tiny_policy):
    return tiny_policy(tmp_path_factory.mktemp("shield") / "policy.pt", "shield", {"loco_model": "models/loco"})


def test_expert_group_follows_the_env_guidance(shield):
    cfg = NavEnvCfg(num_envs=4, backend="cpu", sim_device="cpu", num_threads=1, shield_model=str(shield),
                    expert_obs=True)
    cfg.scene.scatter_bank_size = cfg.scene.maze_bank_size = cfg.scene.pairs_per_layout = 2
    cfg.curriculum.fixed_level, cfg.curriculum.no_dynamic_prob = 3, 0.0  # 3 ping-pong obstacles in Scatter worlds
    env = NavEnv(cfg)
    obs = env.reset()
    slots = int(env.dynamic_slots.numel())
    assert obs["expert"].shape == (4, HEAD_DIM + 4 * slots + 2 * cfg.expert_path_points)
    goal_b, clearance, path_b, moving_b = unpack(obs["expert"])
    assert torch.allclose(goal_b, obs["proprio"][:, 6:8]) and path_b.shape == (4, cfg.expert_path_points, 2)
    assert torch.allclose(clearance, env.layout.footprint_gaps(env.body.base_pos_w[:, :2]).amin(1))
    # the moving obstacles where the layout has them (robot at the origin, yaw frame), FAR_M in empty slots
    active = env.layout.kind[:, env.dynamic_slots] >= 0
    assert moving_b.shape == (4, slots, 4) and bool(active.any()) and bool((moving_b[~active][:, :2] == FAR_M).all())
    dist_m = (env.layout.center_xy_m[:, env.dynamic_slots] - env.body.base_pos_w[:, None, :2]).norm(dim=-1)
    assert torch.allclose(moving_b[..., :2].norm(dim=-1)[active], dist_m[active], atol=1e-5)
    speed = env.motion.velocity_xy.norm(dim=-1)  # velocities turn with the yaw frame: their speed stays
    assert torch.allclose(moving_b[..., 2:].norm(dim=-1)[active], speed[active], atol=1e-5)
    teacher = GuidanceExpertModel(obs, {"teacher": ["expert"]}, "teacher", 3, **vars(GuidanceExpertCfg()))
    command = teacher(obs)
    yaw = env.body.base_yaw_rad
    c, s = torch.cos(yaw), torch.sin(yaw)
    travel_w = torch.stack([c * command[:, 0] - s * command[:, 1], s * command[:, 0] + c * command[:, 1]], dim=1)
    maze = env.env_type == MAZE
    # in a maze corridor the command moves the way the maze's guidance points (the field's descent)
    assert bool(((travel_w * env.guide_w).sum(1)[maze] > 0).all())


def test_nav_distill_resumes_in_nav_and_exports(shield, tmp_path, capsys):
    run, ppo_run, out = tmp_path / "distill", tmp_path / "ppo", tmp_path / "export"
    common = ["--num-envs", "4", "--device", "cpu", "--backend", "cpu", "--shield", str(shield)]
    sets = [x for kv in TINY for x in ("--set", kv)]
    train_main(["nav-distill", "--max-iterations", "2", "--run-dir", str(run), *common, *sets,
                "--set", "agent.distillation.gradient_length=4", "--set", "agent.expert_drives_iterations=1"])
    ckpt = torch.load(run / "model_1.pt", weights_only=False)
    assert ckpt["infos"]["algorithm"] == "distillation" and "actor_state_dict" in ckpt
    assert "expert" in ckpt["infos"]["obs_dims"]
    train_main(["nav", "--resume", str(run), "--max-iterations", "1", "--run-dir", str(ppo_run), *common, *sets,
                "--set", "agent.ppo.num_learning_epochs=1"])
    log = capsys.readouterr().out
    assert "trained by distillation" in log
    resumed = torch.load(ppo_run / "model_2.pt", weights_only=False)
    assert resumed["infos"]["algorithm"] == "ppo" and resumed["infos"]["task"] == "nav"
    export_main([str(run), "--out", str(out)])
    assert (out / "policy.onnx").is_file() and (out / "policy.pt").is_file()


def test_imitation_gap_compares_the_students_commands_with_the_experts_labels(shield, tmp_path):
    from reasan import config
    from reasan.cli.train import TrainCfg
    from reasan.experts.imitation_gap import COLUMNS, format_gap, measure_gap
    from reasan.tasks.registry import get_task
    from reasan.train.runner import Trainer

    task = get_task("nav-distill")
    cfg = TrainCfg(env=task.env_cfg(), agent=task.agent_cfg())
    config.apply_overrides(cfg, TINY + ["env.num_envs=4", "env.backend=cpu", f"env.shield_model={shield}",
                                  "agent.distillation.gradient_length=4"])
    env = task.make_env(cfg.env)
    alg = Trainer(task, cfg.env, cfg.agent, env, tmp_path, device="cpu").alg
    limit = cfg.agent.expert.max_yaw_rate_rad_s
    own = measure_gap(alg, env, 6, limit, expert_drives=True)  # the expert against itself: no gap
    assert own["all"]["steps"] == 6 * 4 and set(own["all"]) == set(COLUMNS)
    assert all(r["velocity_error_m_s"] == 0.0 and r["angle_deg"] == 0.0 for r in own.values())
    untrained = measure_gap(alg, env, 6, limit)  # an untrained student is far from the expert's labels
    assert untrained["all"]["velocity_error_m_s"] > 0.05
    assert sum(r["steps"] for name, r in untrained.items() if name != "all") <= 6 * 4
    assert "going, Maze" in format_gap(untrained)


@pytest.mark.skipif(not all(p.is_file() for p in SHIPPED), reason="needs the shipped loco and shield models")
def test_expert_systems_run_a_short_episode_towards_the_goal():
    cfg = ScenarioCfg(scenario="scasparse", episodes=2, episode_s=3.0, domain_rand=False)
    systems = make_systems(["expert", "expert-direct", "expert-cbf", "expert-predictive"])
    assert [s.label for s in systems] == [EXPERT, EXPERT_DIRECT, EXPERT_CBF, EXPERT_PREDICTIVE]
    assert all(s.top == "expert" and s.nav is None for s in systems)
    assert systems[0].shield is not None and all(s.shield is None for s in systems[1:])
    result = run_scenario(cfg, systems)
    for label in (EXPERT, EXPERT_DIRECT, EXPERT_CBF, EXPERT_PREDICTIVE):
        trace = result["traces"][label].arrays()
        start, end = trace["xy"][[0, -1]], trace["goal"][0]
        assert ((end[None] - start) ** 2).sum(-1).argmin() == 1  # it came closer to the goal
        assert abs(trace["command"][:, :2]).max() > 0.3
    direct = result["traces"][EXPERT_DIRECT].arrays()
    assert np.array_equal(direct["command"], direct["output"])  # nothing between the expert and the loco


@pytest.mark.skipif(not all(p.is_file() for p in SHIPPED), reason="needs the shipped loco and shield models")
def test_a_scene_without_a_map_is_one_line(cli_error):
    from reasan.cli import play

    with pytest.raises(ReasanError, match="mesh scene .* has no occupancy grid") as err:
        run_scenario(ScenarioCfg(scenario="mesh"), make_systems(["expert"]))
    assert "\n" not in str(err.value)
    line = cli_error(play.main, ["mesh", "--modules", "expert", "--episodes", "1"])
    assert "expert (map)" in line and "occupancy grid" in line
