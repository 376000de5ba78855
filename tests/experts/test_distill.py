"""Distilling the safety expert into the shield actor (rsl-rl Distillation, DAgger), and PPO from the student."""

from __future__ import annotations

import pytest
import torch

from reasan.cli.export import main as export_main
from reasan.cli.train import main as train_main
from reasan.errors import ReasanError
from reasan.experts.teacher import CLEAN_RAYS_GROUP, EXPERT_GROUP, unpack
from reasan.tasks.registry import get_task
from reasan.train.checkpoint import latest_checkpoint, load_checkpoint
from reasan.train.runner import Trainer

ENVS = ["--num-envs", "16", "--device", "cpu", "--set", "agent.ppo.num_mini_batches=2"]


@pytest.fixture(scope="module")
def distilled(tmp_path_factory):
    run = tmp_path_factory.mktemp("distill") / "run"
    train_main(["shield-distill", *ENVS, "--max-iterations", "3", "--run-dir", str(run),
                "--set", "agent.expert_drives_iterations=1"])
    return run


def test_student_learns_the_expert_labels(tmp_path):
    task = get_task("shield-distill")
    env_cfg, agent = task.env_cfg(), task.agent_cfg()
    env_cfg.num_envs, agent.expert_drives_iterations = 16, 100
    env = task.make_env(env_cfg)
    trainer = Trainer(task, env_cfg, agent, env, tmp_path, device="cpu")
    losses = []
    for _ in range(10):
        trainer.train(1, verbose=False)
        losses.append(trainer.last_losses["behavior"])
    assert sum(losses[-3:]) / 3 < 0.8 * losses[0]  # imitation makes progress on the expert's own commands
    obs = env.get_observations()
    command, _, lag_s, cons = unpack(obs[EXPERT_GROUP])
    assert torch.allclose(command, env.commands) and bool((lag_s > 0.05).all())
    assert cons.distance_m.shape == (16, env_cfg.expert_obstacles)


def test_distill_checkpoint_holds_the_student_as_actor(distilled):
    ckpt = load_checkpoint(latest_checkpoint(distilled))
    assert ckpt["infos"]["algorithm"] == "distillation" and "actor_state_dict" in ckpt
    assert "critic_state_dict" not in ckpt and "student_state_dict" not in ckpt


def test_ppo_fine_tunes_the_student_and_export_works(distilled, tmp_path, capsys):
    student = load_checkpoint(latest_checkpoint(distilled))["actor_state_dict"]
    run = tmp_path / "ppo"
    train_main(["shield-stage2", "--resume", str(distilled), *ENVS, "--max-iterations", "1", "--run-dir", str(run),
                "--set", "agent.critic_warmup_iterations=1"])
    assert "the critic starts from fresh weights" in capsys.readouterr().out
    ckpt = load_checkpoint(latest_checkpoint(run))
    assert ckpt["infos"]["algorithm"] == "ppo" and ckpt["infos"]["ppo_start_iteration"] == 3
    assert "critic_state_dict" in ckpt
    # the critic warm-up kept the student's weights while the critic learned
    assert all(torch.equal(ckpt["actor_state_dict"][k], v) for k, v in student.items())
    export_main([str(run), "--out", str(tmp_path / "exported")])
    assert (tmp_path / "exported" / "policy.onnx").is_file()


def test_distillation_resumes_a_ppo_checkpoint(distilled, tmp_path, capsys):
    ppo_run = tmp_path / "ppo"
    train_main(["shield-stage2", "--resume", str(distilled), *ENVS, "--max-iterations", "1", "--run-dir", str(ppo_run)])
    back = tmp_path / "back"
    train_main(["shield-distill", "--resume", str(ppo_run), *ENVS, "--max-iterations", "1", "--run-dir", str(back)])
    assert "the student starts from the PPO checkpoint's actor" in capsys.readouterr().out
    assert load_checkpoint(latest_checkpoint(back))["infos"]["algorithm"] == "distillation"


def test_resumed_distillation_takes_the_new_learning_rate(distilled, tmp_path):
    run = tmp_path / "slower"
    train_main(["shield-distill", "--resume", str(distilled), *ENVS, "--max-iterations", "1", "--run-dir", str(run),
                "--set", "agent.distillation.learning_rate=2.5e-4"])
    ckpt = load_checkpoint(latest_checkpoint(run))
    assert ckpt["infos"]["agent_cfg"]["distillation"]["learning_rate"] == 2.5e-4
    assert [g["lr"] for g in ckpt["optimizer_state_dict"]["param_groups"]] == [2.5e-4]


@pytest.mark.parametrize("override,message", [
    ("agent.expert_name=oracle", "unknown expert 'oracle'"),
    ("agent.expert.static_margin_m=0", "static_margin_m=0.0 must be positive"),
    ("agent.expert.alpha=-1", "alpha=-1.0 must be positive"),
])
def test_bad_expert_settings_are_one_line_errors(cli_error, tmp_path, override, message):
    line = cli_error(train_main, ["shield-distill", *ENVS, "--set", override, "--run-dir", str(tmp_path / "r")])
    assert message in line
    assert not (tmp_path / "r").exists()  # refused before any work


def test_bad_predictive_settings_are_one_line_errors(cli_error, tmp_path):
    line = cli_error(train_main, ["shield-distill", *ENVS, "--set", "agent.expert_name=ray-predictive", "--set",
                                  "agent.predictive.dynamic_margin_m=0", "--run-dir", str(tmp_path / "r")])
    assert "dynamic_margin_m=0.0 must be positive" in line
    assert not (tmp_path / "r").exists()


def test_action_loss_weights_weigh_each_action_of_the_imitation_loss():
    from types import SimpleNamespace

    from reasan.experts.distill import weight_actions

    student, expert = torch.zeros(4, 3), torch.tensor([[1.0, 1.0, 5.0]]).expand(4, 3)
    alg = SimpleNamespace(loss_fn=torch.nn.functional.mse_loss, device="cpu")
    weight_actions(alg, (1.0, 1.0, 1.0), 3)  # equal weights: rsl-rl's own loss
    assert float(alg.loss_fn(student, expert)) == pytest.approx(float(torch.nn.functional.mse_loss(student, expert)))
    alg = SimpleNamespace(loss_fn=torch.nn.functional.mse_loss, device="cpu")
    weight_actions(alg, (1.0, 1.0, 0.0), 3)  # the third action no longer counts
    assert float(alg.loss_fn(student, expert)) == pytest.approx(1.0)
    with pytest.raises(ReasanError, match="has 2 weights; the student has 3 actions"):
        weight_actions(SimpleNamespace(loss_fn=torch.nn.functional.mse_loss, device="cpu"), (1.0, 0.5), 3)


def test_weighted_distillation_trains_and_records_its_weights(distilled, tmp_path):
    run = tmp_path / "weighted"
    train_main(["shield-distill", *ENVS, "--resume", str(distilled), "--max-iterations", "1", "--run-dir", str(run),
                "--set", "agent.action_loss_weights=(1, 1, 0.25)"])
    ckpt = load_checkpoint(latest_checkpoint(run))
    assert tuple(ckpt["infos"]["agent_cfg"]["action_loss_weights"]) == (1.0, 1.0, 0.25)


@pytest.mark.parametrize("weights", ["(1, -1, 1)", "(0, 0, 0)"])
def test_bad_action_loss_weights_are_one_line_errors(cli_error, tmp_path, weights):
    line = cli_error(train_main, ["shield-distill", *ENVS, "--set", f"agent.action_loss_weights={weights}",
                                  "--run-dir", str(tmp_path / "r")])
    assert "agent.action_loss_weights" in line and "non-negative with a positive sum" in line
    assert not (tmp_path / "r").exists()


def test_ray_cbf_teacher_labels_from_the_students_rays_without_their_noise(tmp_path):
    from reasan.experts.ray_cbf import RayCbfShield

    task = get_task("shield-distill")
    env_cfg, agent = task.env_cfg(), task.agent_cfg()
    env_cfg.num_envs, agent.expert_name = 8, "ray-cbf"
    env = task.make_env(env_cfg)
    trainer = Trainer(task, env_cfg, agent, env, tmp_path, device="cpu")
    teacher, obs = trainer.alg.teacher, env.get_observations()
    # the student's rays carry the training noise, the teacher's are the same rays without it
    assert (obs["rays"] - obs[CLEAN_RAYS_GROUP]).abs().max() > 0.01
    assert torch.allclose(obs[CLEAN_RAYS_GROUP], env.ray_obs(noise=False))
    reference = RayCbfShield(8, teacher.shield.cfg)
    for _ in range(5):  # stateful: the range-rate filter follows the episode
        label = teacher(obs)
        assert torch.allclose(label, reference.act(obs["proprio"], obs[CLEAN_RAYS_GROUP]))
        obs, _, dones, _ = env.step(label)
    dones = torch.zeros(8, dtype=torch.bool)
    dones[0] = True
    teacher.reset(dones)
    assert torch.isnan(teacher.shield.previous_points_b[0]).all() and torch.isfinite(teacher.shield.previous_points_b[1:]).any()


@pytest.mark.parametrize("expert", ["predictive", "ray-predictive"])
def test_predictive_teachers_label_like_their_benchmark_rows(tmp_path, expert):
    from reasan.experts.predictive import predictive_command
    from reasan.experts.ray_predictive import RayPredictiveCfg, RayPredictiveShield

    task = get_task("shield-distill")
    env_cfg, agent = task.env_cfg(), task.agent_cfg()
    env_cfg.num_envs, agent.expert_name = 8, expert
    agent.predictive.horizon_s = 1.2
    env = task.make_env(env_cfg)
    trainer = Trainer(task, env_cfg, agent, env, tmp_path, device="cpu")
    teacher, obs = trainer.alg.teacher, env.get_observations()
    assert teacher.cfg.horizon_s == 1.2  # agent.predictive, not agent.expert, configures it
    reference = RayPredictiveShield(8, RayPredictiveCfg(predictive=teacher.cfg)) if expert == "ray-predictive" else None
    for _ in range(5):
        label = teacher(obs)
        if reference is None:
            command, vel_b, lag_s, cons = unpack(obs[EXPERT_GROUP])
            want = predictive_command(command, vel_b, cons, teacher.cfg, lag_s=lag_s)
        else:
            want = reference.act(obs["proprio"], obs[CLEAN_RAYS_GROUP])
        assert torch.allclose(label, want)
        obs, _, dones, _ = env.step(label)
