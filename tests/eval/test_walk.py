"""The walk tour and the tracking benchmark on the tiny exported ONNX policy (real MuJoCo, real ORT)."""

from __future__ import annotations

import math

import pytest

from reasan.policies.runners import TorchOnnxPolicy
from reasan.errors import ReasanError
from reasan.eval import walk
from reasan.eval.walk import EVAL_CATEGORIES, Segment, run_benchmark, run_tour

SHORT_TOUR = (
    Segment("stand", (0.0, 0.0, 0.0), 1.5),
    Segment("forward 0.5", (0.5, 0.0, 0.0), 1.5),
    Segment("turn", (0.0, 0.0, 1.0), 1.2),
)


@pytest.fixture
def policy(exported):
    return TorchOnnxPolicy(exported / "policy.onnx", batch=1)


def test_run_tour_returns_result_per_segment(policy):
    frames = []
    results, falls = run_tour(policy, segments=SHORT_TOUR, seed=0, frame_callback=frames.append)
    assert [r.name for r in results] == [s.name for s in SHORT_TOUR]
    assert [r.command for r in results] == [s.command for s in SHORT_TOUR]
    assert isinstance(falls, int) and falls >= 0
    assert len(frames) == sum(round(s.duration_s / 0.02) for s in SHORT_TOUR)  # one callback per policy step
    for r in results:
        assert len(r.mean_velocity) == 3
        assert all(math.isfinite(v) for v in (*r.mean_velocity, r.lin_error_m_s, r.yaw_error_rad_s))
        assert r.lin_error_m_s >= 0 and r.yaw_error_rad_s >= 0
        if falls == 0:
            # mean of |v - c| is at least |mean v - c| (triangle inequality over the same steps)
            lin_gap = math.hypot(r.mean_velocity[0] - r.command[0], r.mean_velocity[1] - r.command[1])
            assert r.lin_error_m_s >= lin_gap - 1e-5
            assert r.yaw_error_rad_s >= abs(r.mean_velocity[2] - r.command[2]) - 1e-5


def test_run_tour_is_deterministic(policy):
    tour = SHORT_TOUR[:2]
    first, falls_a = run_tour(policy, segments=tour, seed=1)
    second, falls_b = run_tour(policy, segments=tour, seed=1)
    assert falls_a == falls_b
    for a, b in zip(first, second):
        assert a.lin_error_m_s == pytest.approx(b.lin_error_m_s, abs=1e-6)
        assert a.mean_velocity == pytest.approx(b.mean_velocity, abs=1e-6)


def test_run_benchmark_small(exported):
    episodes = 4
    policy = TorchOnnxPolicy(exported / "policy.onnx", batch=episodes)
    summary = run_benchmark(policy, episodes=episodes, episode_s=2.0, segment_s=2.0, seed=0)
    assert summary["episodes"] == episodes and summary["episode_s"] == 2.0
    assert 0.0 <= summary["falls_percent"] <= 100.0
    assert set(summary["families"]) == set(EVAL_CATEGORIES)
    counted = sum(row["segments"] for row in summary["families"].values())
    assert counted == round(episodes * (1 - summary["falls_percent"] / 100))  # one segment per robot
    for row in summary["families"].values():
        assert isinstance(row["pass"], bool)
        if row["segments"]:
            assert math.isfinite(row["lin_error_m_s"]) and math.isfinite(row["yaw_error_rad_s"])
        else:
            assert math.isnan(row["lin_error_m_s"]) and row["pass"] is False


def test_eval_categories_within_bounds():
    for u in ((0.0, 0.0), (0.999, 0.25), (0.5, 0.75), (0.999, 0.999)):
        vx, vy, wz = EVAL_CATEGORIES["walk |v|<=1.5"](u)
        assert abs(vx) <= 1.5 and abs(vy) <= 1.0 and wz == 0.0
        assert abs(EVAL_CATEGORIES["yaw |wz|<=2"](u)[2]) <= 2.0
        assert abs(EVAL_CATEGORIES["lateral +-1.0"](u)[1]) == 1.0


def test_check_policy_rejects_wrong_obs_size(policy):
    policy.obs_dim = 60
    with pytest.raises(ReasanError, match="expects 60 observations but the loco task gives 45"):
        run_tour(policy, segments=SHORT_TOUR[:1])


def test_eval_env_cfg_flags():
    cfg = walk.eval_env_cfg(3, 5.0, randomize=False, seed=7)
    assert cfg.num_envs == 3 and cfg.seed == 7 and cfg.episode_length_s == 5.0 and cfg.backend == "cpu"
    assert not cfg.domain_rand.enabled and not cfg.noise.enabled
    cfg = walk.eval_env_cfg(3, 5.0, randomize=True, seed=7)
    assert cfg.domain_rand.enabled and cfg.noise.enabled


def test_eval_env_cfg_on_terrain_holds_robots_spread_over_the_rows():
    cfg = walk.eval_env_cfg(10, 5.0, randomize=False, seed=7, terrain="rough")
    assert cfg.terrain.kind == "rough" and not cfg.terrain_curriculum and cfg.backend == "cpu"
    env = walk.make_env(cfg)
    assert env.sim.model.nhfield == 1
    assert env.terrain_rows(env.levels).tolist() == list(range(10))  # one robot per difficulty row


def test_run_benchmark_on_rough_terrain(exported):
    episodes = 4
    policy = TorchOnnxPolicy(exported / "policy.onnx", batch=episodes)
    summary = run_benchmark(policy, episodes=episodes, episode_s=2.0, segment_s=2.0, seed=0, terrain="rough")
    assert summary["terrain"] == "rough" and set(summary["families"]) == set(EVAL_CATEGORIES)
    counted = sum(row["segments"] for row in summary["families"].values())
    assert counted == round(episodes * (1 - summary["falls_percent"] / 100))


def test_the_benchmark_prints_each_figure_beside_its_bar(exported, capsys):
    from reasan.cli.play import print_benchmark

    episodes = 2
    policy = TorchOnnxPolicy(exported / "policy.onnx", batch=episodes)
    summary = run_benchmark(policy, episodes=episodes, episode_s=2.0, segment_s=2.0, seed=0)
    assert {n: (row["bar_lin_m_s"], row["bar_yaw_rad_s"]) for n, row in summary["families"].items()} == walk.BARS
    assert summary["max_falls_percent"] == walk.MAX_FALLS_PERCENT
    print_benchmark(summary)
    out = capsys.readouterr().out
    rows = {line.split("  ")[0]: line for line in out.splitlines()}
    assert "(bar <= 0.15)" in rows["walk |v|<=1.5"] and "(bar <= 0.20)" in rows["yaw |wz|<=2"]
    assert "(bar <= 0.30)" in rows["forward 2.5"]
    assert f"(bar < {walk.MAX_FALLS_PERCENT:g} %)" in out and "README" in out
