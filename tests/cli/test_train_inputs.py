"""reasan-train refuses bad numbers, devices and run folders before any work, and records each run's config."""

from __future__ import annotations

import json

import pytest

from reasan.cli import train as train_cli


@pytest.fixture(autouse=True)
def in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


@pytest.mark.parametrize("argv, expected", [
    (["--num-envs", "0"], "--num-envs / env.num_envs must be at least 1"),
    (["--max-iterations", "0"], "--max-iterations / agent.max_iterations must be at least 1"),
    (["--minutes", "-1"], "--minutes must be positive"),
    (["--set", "agent.save_interval=0"], "agent.save_interval must be at least 1"),
    (["--set", "agent.num_steps_per_env=0"], "agent.num_steps_per_env must be at least 1"),
    (["--set", "agent.ppo.learning_rate=-1e-3"], "agent.ppo.learning_rate must be positive"),
    (["--device", "bogus"], "unknown device 'bogus'"),
    (["--backend", "bogus"], "unknown --backend 'bogus'; valid backends: cpu, warp"),
])
def test_bad_values_are_one_line_errors(argv, expected, capsys, tmp_path, cli_error):
    msg = cli_error(train_cli.main, ["loco", *argv, "--run-dir", str(tmp_path / "run")])
    assert expected in msg
    assert not (tmp_path / "run").exists(), "nothing may be written before the inputs are checked"


def test_a_run_folder_with_checkpoints_is_not_overwritten(capsys, tmp_path, cli_error):
    run = tmp_path / "run"
    argv = ["loco", "--num-envs", "4", "--max-iterations", "1", "--device", "cpu", "--backend", "cpu",
            "--set", "agent.num_steps_per_env=4", "--set", "env.num_threads=1", "--run-dir", str(run)]
    train_cli.main(argv)
    first = sorted(run.glob("model_*.pt"))
    assert len(first) == 1
    stamp = first[0].stat().st_mtime_ns
    config = json.loads((run / "config.json").read_text())
    assert config["env"]["num_envs"] == 4 and config["agent"]["num_steps_per_env"] == 4
    assert config["command"][0] == "reasan-train" and "torch" in config["versions"]
    msg = cli_error(train_cli.main, argv)
    assert "already holds checkpoints (model_0.pt)" in msg and f"--resume {run}" in msg
    assert first[0].stat().st_mtime_ns == stamp
    train_cli.main(["loco", "--resume", str(run), "--max-iterations", "1", "--device", "cpu"])
    assert sorted(p.name for p in run.glob("model_*.pt")) == ["model_0.pt", "model_1.pt"]
