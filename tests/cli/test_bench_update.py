"""reasan-bench update: a real profiled loco PPO iteration reports its phases, host syncs and operators."""

from reasan.cli.bench import main as bench_main
from reasan.cli.bench_update import bench_update


def test_update_profile_has_phases_and_operators():
    r = bench_update(num_envs=4, backend="cpu", device="cpu", threads=1, iterations=1,
                     overrides=["agent.ppo.num_mini_batches=2", "agent.ppo.num_learning_epochs=1"])
    phases = r["phases_ms"]
    assert set(phases) == {"collect", "returns", "update"} and phases["update"] > 0.0 and phases["collect"] > 0.0
    assert r["profiled_iteration_ms"] >= phases["collect"] and r["env_steps_per_s"] > 0.0
    assert r["ppo"]["epochs"] == 1 and r["ppo"]["mini_batches"] == 2
    assert r["scalar_reads"] > 0  # PPO reads its losses with .item(): the profile must see them
    assert r["top_ops"] and all(op["calls"] > 0 for op in r["top_ops"])
    parts = r["collect_parts_ms"]  # the collection's sub-ranges nest inside it
    assert parts["env.physics"] > 0.0 and parts["collect.act"] > 0.0
    assert parts["collect.act"] + parts["collect.env_step"] <= phases["collect"] + 1e-6
    assert parts["env.physics"] <= parts["collect.env_step"] + 1e-6


def test_update_cli_prints_and_writes(tmp_path, capsys):
    out = tmp_path / "update.json"
    bench_main(["update", "--num-envs", "4", "--device", "cpu", "--backend", "cpu", "--train-iterations", "1",
                "--set", "agent.ppo.num_mini_batches=2", "--out", str(out)])
    text = capsys.readouterr().out
    assert "host syncs" in text and "env-steps/s with the update" in text and out.is_file()
