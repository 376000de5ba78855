"""The shield benchmark (herding, softchase, free space) in CPU MuJoCo with the shipped loco model, on a tiny
shield checkpoint from one PPO iteration, plus the metrics helpers on hand-computed values."""

from __future__ import annotations

import json
import math

import pytest
import torch

from reasan.cli import play as play_cli
from reasan.errors import ReasanError
from reasan.eval import metrics, shield_eval
from reasan.eval.shield_eval import PassThrough, ShieldBenchCfg, load_shield, run_scenario
from reasan.policies.agent import RayAgentCfg, RayEncoderCfg, RecurrentModelCfg
from reasan.tasks.shield import ShieldEnv, ShieldEnvCfg

LOCO = shield_eval.DEFAULT_LOCO
pytestmark = pytest.mark.skipif(not (LOCO / "policy.pt").is_file() or not (LOCO / "response.json").is_file(),
                                reason="needs the shipped loco model (policy.pt, response.json)")
N = 4


@pytest.fixture(scope="module")
def shield_run(tmp_path_factory):
    """Run folder after one PPO iteration of a tiny shield agent on 8 kinematic worlds (model_0.pt)."""
    from reasan.tasks.registry import get_task
    from reasan.train.runner import Trainer

    cfg = ShieldEnvCfg(num_envs=8, seed=3, fidelity="kinematic", sim_device="cpu", loco_model=str(LOCO))
    cfg.scene.bank_size = 8
    agent = RayAgentCfg(model=RecurrentModelCfg(rnn_hidden_dim=8, hidden_dims=(16,)),
                        actor_rays=RayEncoderCfg(conv_channels=(2, 2, 2), mlp_dims=(8,), out_dim=4),
                        critic_rays=RayEncoderCfg(conv_channels=(2, 2, 2), mlp_dims=(8,), out_dim=4),
                        num_steps_per_env=4)
    agent.ppo.num_learning_epochs, agent.ppo.num_mini_batches = 1, 2
    run = tmp_path_factory.mktemp("shield") / "run"
    torch.manual_seed(0)
    Trainer(get_task("shield"), cfg, agent, ShieldEnv(cfg), run).train(1, verbose=False)
    return run


def bench(**kw) -> ShieldBenchCfg:
    base = dict(episodes=N, herding_s=4.0, softchase_s=1.5, free_s=1.0)
    return ShieldBenchCfg(**{**base, **kw})


# -- metrics ------------------------------------------------------------------------------------------
def test_metrics_hand_computed():
    assert metrics.percent([True, False, False, True]) == 50.0
    assert math.isnan(metrics.percent([]))
    assert metrics.outcome_percentages(["success", "timeout", "success", "termination"]) == {
        "success": 50.0, "termination": 25.0, "timeout": 25.0}
    with pytest.raises(ValueError, match="unknown outcome"):
        metrics.outcome_percentages(["crash"])
    assert metrics.mean_std([1.0, 3.0]) == (2.0, 1.0)
    assert metrics.mean_std([5.0]) == (5.0, 0.0)
    assert metrics.collisions_per_minute(3, 90.0) == 2.0
    assert math.isnan(metrics.collisions_per_minute(1, 0.0))
    per_seed = [{"success": 90.0, "rate": 1.0}, {"success": 80.0, "rate": 2.0}, {"success": 100.0, "rate": 3.0}]
    summary = metrics.summarize_seeds(per_seed)
    assert summary["success"]["mean"] == 90.0 and summary["success"]["per_seed"] == [90.0, 80.0, 100.0]
    assert summary["success"]["std"] == pytest.approx(math.sqrt(200.0 / 3.0))
    assert json.loads(json.dumps(summary)) == summary
    assert metrics.format_mean_std({"mean": 93.0, "std": 2.06}) == "93.0 ± 2.1"
    assert metrics.format_mean_std(0.12345, digits=3) == "0.123"
    table = metrics.format_table([("success %", {"A": summary["success"], "B": 12.0}, 1),
                                  ("rate", {"A": summary["rate"]}, 2)], ["A", "B"], "title")
    lines = table.splitlines()
    assert lines[0] == "title" and lines[1].split() == ["A", "B"]
    assert lines[3].split() == ["success", "%", "90.0", "±", "8.2", "12.0"]
    assert lines[4].split() == ["rate", "2.00", "±", "0.82", "-"]


def test_pass_through_returns_the_command():
    proprio, rays = torch.randn(3, 12), torch.rand(3, 180)
    out = PassThrough(3).act(proprio, rays)
    assert torch.equal(out, proprio[:, 6:9])
    with pytest.raises(ReasanError, match="expects 180 values"):
        PassThrough(3).act(proprio, rays[:, :90])


# -- scenario setups ----------------------------------------------------------------------------------
def test_herding_env_setup():
    env = ShieldEnv(shield_eval.herding_env_cfg(bench(), seed=1))
    lay = env.layout
    assert not (lay.kind[:, : env.bank.max_obstacles] >= 0).any()  # no static obstacles
    dyn = env.dynamic_slots
    assert dyn.numel() == 1 and (lay.kind[:, dyn] == 0).all() and torch.allclose(lay.half_extent_m[:, dyn], torch.tensor(0.3))
    dist = env.motion.pos.norm(dim=-1)
    assert ((dist >= 3.0) & (dist <= 4.0)).all() and torch.allclose(env.motion.speed, torch.tensor(1.0))
    aim = env.motion.target + env.motion.pos  # first target mirrors the start through the robot
    assert aim.abs().max() < 1e-5
    assert env.cfg.fidelity == "physics" and env.cfg.domain_rand and env.cfg.backend == "cpu"


def test_softchase_and_free_space_env_setup():
    env = ShieldEnv(shield_eval.softchase_env_cfg(bench(), seed=2))
    assert (env.levels == 9).all() and not env.returning.any()
    assert ((env.layout.kind[:, env.dynamic_slots] >= 0).sum(dim=1) == 3).all()
    assert env.cfg.motion.speed_range_m_s == (0.5, 1.5) and (env.layout.kind[:, : env.bank.max_obstacles] >= 0).any()
    env = ShieldEnv(shield_eval.free_space_env_cfg(bench(), seed=2))
    assert not (env.layout.kind >= 0).any() and (env.ray_dist_m == env.cfg.ray_clip_m).all()


# -- benchmarks ---------------------------------------------------------------------------------------
def test_herding(shield_run):
    base = run_scenario("herding", PassThrough(N), bench(), seed=0)
    assert base["collision_free_percent"] == 0.0  # standing still, the cylinder walks through the robot
    assert base["collisions_per_min"] > 60.0 / 4.0 and base["unstable_episodes"] == 0.0
    rea = run_scenario("herding", load_shield(shield_run, N), bench(), seed=0)
    assert 0.0 <= rea["collision_free_percent"] <= 100.0 and 0.0 <= rea["termination_percent"] <= 100.0
    assert rea["collisions_per_min"] >= 0.0


def test_softchase(shield_run):
    for policy in (PassThrough(N), load_shield(shield_run, N)):
        m = run_scenario("softchase", policy, bench(), seed=0)
        parts = m["success_percent"] + m["collision_percent"] + m["termination_percent"]
        assert parts == pytest.approx(100.0) and all(0.0 <= m[k] <= 100.0 for k in m if k.endswith("_percent"))
        assert m["collisions_per_min"] >= 0.0


def test_free_space_difference(shield_run):
    base = run_scenario("free_space", PassThrough(N), bench(), seed=0)
    assert base["lin_diff_m_s"] == 0.0 and base["yaw_diff_rad_s"] == 0.0
    rea = run_scenario("free_space", load_shield(shield_run, N), bench(), seed=0)
    assert math.isfinite(rea["lin_diff_m_s"]) and rea["lin_diff_m_s"] > 0.0 and rea["yaw_diff_rad_s"] > 0.0


def test_run_benchmark_json_and_table():
    results = shield_eval.run_benchmark({"A": PassThrough(2), "B": PassThrough(2)},
                                        bench(episodes=2, seeds=(0, 1), herding_s=1.0), scenarios=("herding",))
    assert json.loads(json.dumps(results)) == results
    stat = results["herding"]["A"]["collision_free_percent"]
    assert len(stat["per_seed"]) == 2 and stat == results["herding"]["B"]["collision_free_percent"]
    text = shield_eval.format_results(results)
    assert "herding: no collision %" in text and "softchase" not in text and " A " in text.splitlines()[1] + " "


# -- CLI ----------------------------------------------------------------------------------------------
def test_play_herding_cli(shield_run, tmp_path, capsys):
    out = tmp_path / "herding.json"
    play_cli.main(["herding", "--shield", str(shield_run), "--episodes", "2", "--out", str(out)])
    printed = capsys.readouterr().out
    assert "herding: no collision %" in printed and "REA" in printed and "pass-through" in printed
    result = json.loads(out.read_text())
    assert set(result["herding"]) == {"REA", "pass-through"} and result["config"]["episodes"] == 2


def test_play_shield_errors(tmp_path, capsys, monkeypatch, cli_error):
    msg = cli_error(play_cli.main, ["herdng"])
    assert "valid scenarios: walk, herding, softchase, shield-bench" in msg
    msg = cli_error(play_cli.main, ["shield-bench", "--shield", str(tmp_path / "none")])
    assert "none" in msg and "models/shield" in msg and "reasan-train shield" in msg and "reasan-export" in msg
    monkeypatch.setattr(play_cli, "MODELS_DIR", tmp_path)  # no models/shield there
    monkeypatch.setattr(shield_eval, "DEFAULT_SHIELD", tmp_path / "shield")
    msg = cli_error(play_cli.main, ["softchase", "--loco", str(LOCO)])
    assert "no shield model" in msg and "reasan-train shield" in msg and "reasan-export" in msg


def test_load_shield_rejects_other_families(tmp_path):
    with pytest.raises(ReasanError, match="is a 'loco' model; the shield benchmark needs a 'shield' model"):
        load_shield(LOCO / "policy.onnx", batch=1)


def test_the_filter_rows_dodge_the_herding_chaser():
    rows = shield_eval.make_rows(["cbf", "ray-predictive", "expert", "predictive"], N, None, LOCO)
    assert list(rows) == [shield_eval.CBF, shield_eval.RAY_PREDICTIVE, shield_eval.EXPERT, shield_eval.PREDICTIVE]
    for label, policy in rows.items():
        m = run_scenario("herding", policy, bench(), seed=0)
        assert m["collision_free_percent"] >= 75.0, label  # pass-through: 0 % (test_herding)


def test_kinematic_fidelity_runs_the_same_scenarios():
    """The training fidelity: the chaser still catches pass-through and the barrier filter still dodges it."""
    kin = bench(fidelity="kinematic")
    rows = shield_eval.make_rows(["pass-through", "cbf"], N, None, LOCO)
    assert run_scenario("herding", rows[shield_eval.PASS_THROUGH], kin, seed=0)["collision_free_percent"] <= 25.0
    assert run_scenario("herding", rows[shield_eval.CBF], kin, seed=0)["collision_free_percent"] >= 75.0
    results = shield_eval.run_benchmark({"A": PassThrough(2)}, bench(episodes=2, fidelity="kinematic", free_s=0.5),
                                        scenarios=("free_space",))
    assert "kinematic fidelity" in shield_eval.format_results(results) and results["config"]["fidelity"] == "kinematic"
    with pytest.raises(ReasanError, match="fidelity 'rigid'; valid: kinematic, physics"):
        run_scenario("herding", PassThrough(N), bench(fidelity="rigid"), seed=0)


def test_play_kinematic_video_is_refused(cli_error, tmp_path):
    msg = cli_error(play_cli.main, ["herding", "--fidelity", "kinematic", "--video", str(tmp_path / "v.mp4")])
    assert "--video renders CPU MuJoCo" in msg and "--fidelity physics" in msg
