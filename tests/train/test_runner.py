"""Training through rsl-rl PPO: checkpoints, TensorBoard, resume and compatibility checks."""

from __future__ import annotations

import shutil

import pytest
import torch

from reasan.errors import ReasanError
from reasan.tasks.registry import get_task
from reasan.train.checkpoint import latest_checkpoint, load_checkpoint, save_atomic
from reasan.train.runner import Trainer, check_compatible, checkpoint_infos, mean_logs

ITERS, ENVS, STEPS = 3, 16, 24


def event_tags(run_dir):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run_dir))
    acc.Reload()
    return acc


def test_training_writes_checkpoint_and_events(trained_run):
    ckpts = sorted(p.name for p in trained_run.glob("model_*.pt"))
    assert ckpts == [f"model_{ITERS - 1}.pt"]
    assert list(trained_run.glob("*.tmp")) == []
    assert list(trained_run.glob("events.out.tfevents.*"))
    acc = event_tags(trained_run)
    scalars = acc.Tags()["scalars"]
    assert "Perf/env_steps_per_s" in scalars
    assert any(t.startswith("Loss/") for t in scalars)
    assert "sim/unstable_resets_total" in scalars
    assert [e.step for e in acc.Scalars("Perf/env_steps_per_s")] == list(range(ITERS))


def test_mean_logs_reads_device_tensors_and_floats_alike():
    logs = {"a": [torch.tensor(1.0), torch.tensor(3.0)], "b": [1.0, 2.0], "c": [torch.tensor(2.0), 4.0]}
    assert mean_logs(logs) == {"a": 2.0, "b": 1.5, "c": 3.0}
    assert mean_logs({"b": [0.5]}) == {"b": 0.5} and mean_logs({}) == {}


def test_env_logs_stay_on_the_device(make_loco_cfg):
    """The step hands back 0-d tensors, not floats: a float would wait for the device at every step."""
    from reasan.tasks.loco import LocoEnv

    env = LocoEnv(make_loco_cfg(2, clean=True))
    env.sim.qvel[0] = float("nan")  # world 0 resets: the ended-episode statistics are logged
    _, _, _, extras = env.step(torch.zeros(2, 12))
    assert any(k.startswith("/episode_reward/") for k in extras["log"])
    for key, value in extras["log"].items():
        if key.startswith(("/episode_reward/", "/termination/", "/sim/")):
            assert isinstance(value, torch.Tensor) and value.dim() == 0, key
    assert env.unstable_resets == 1 and float(extras["log"]["/sim/unstable_resets_total"]) == 1.0


def test_checkpoint_contents(checkpoint_path):
    ckpt = load_checkpoint(checkpoint_path)
    assert ckpt["iter"] == ITERS - 1
    infos = ckpt["infos"]
    assert infos["reasan"] == 1 and infos["task"] == "loco" and infos["family"] == "loco"
    assert infos["obs_dims"] == {"actor": 45, "critic": 88}
    assert infos["num_actions"] == 12
    assert infos["total_env_steps"] == ITERS * STEPS * ENVS
    assert infos["train_seconds"] > 0
    assert infos["env_cfg"]["num_envs"] == ENVS
    assert infos["env_cfg"]["num_threads"] == 1  # the --set override was recorded
    assert "levels" in infos["env_state"]
    assert {"actor_state_dict", "critic_state_dict", "optimizer_state_dict"} <= set(ckpt)
    assert all(torch.isfinite(v).all() for v in ckpt["actor_state_dict"].values() if v.is_floating_point())


def test_resume_continues_iterations(trained_run, tmp_path, capsys):
    from reasan.cli.train import main

    run = tmp_path / "resumed"
    shutil.copytree(trained_run, run)
    main(["loco", "--resume", str(run), "--max-iterations", "2", "--device", "cpu"])
    out = capsys.readouterr().out
    assert f"at iteration {ITERS}" in out
    assert f"it {ITERS + 2}/{ITERS + 2} |" in out  # --max-iterations counted further iterations
    assert f"saved {run / f'model_{ITERS + 1}.pt'} (after iteration {ITERS + 2}; checkpoint names count from 0)" in out
    latest = latest_checkpoint(run)
    assert latest.name == f"model_{ITERS + 1}.pt"
    ckpt = load_checkpoint(latest)
    assert ckpt["iter"] == ITERS + 1 > ITERS - 1
    assert ckpt["infos"]["total_env_steps"] == (ITERS + 2) * STEPS * ENVS
    assert list(run.glob("*.tmp")) == []
    # the original run is untouched
    assert sorted(p.name for p in trained_run.glob("model_*.pt")) == [f"model_{ITERS - 1}.pt"]


def test_trainer_resume_loads_weights(checkpoint_path, tmp_path, make_loco_cfg):
    task = get_task("loco")
    ckpt = load_checkpoint(checkpoint_path)
    env_cfg = make_loco_cfg(ENVS, clean=False)
    agent_cfg = task.agent_cfg()
    env = task.make_env(env_cfg)
    trainer = Trainer(task, env_cfg, agent_cfg, env, tmp_path, device="cpu", resume=checkpoint_path)
    assert trainer.start_iteration == ITERS
    assert trainer.total_env_steps == ITERS * STEPS * ENVS
    saved = trainer.alg.save()
    for key, value in ckpt["actor_state_dict"].items():
        torch.testing.assert_close(saved["actor_state_dict"][key], value)
    # and save() writes an atomic, resumable checkpoint carrying the iteration
    path = trainer.save(7)
    assert path.name == "model_7.pt" and load_checkpoint(path)["iter"] == 7
    assert list(tmp_path.glob("*.tmp")) == []


def test_resume_from_weights_without_optimizer_state(checkpoint_path, tmp_path, make_loco_cfg):
    """A checkpoint slimmed to its weights (to carry it to a GPU job) resumes with a fresh optimizer."""
    task = get_task("loco")
    ckpt = load_checkpoint(checkpoint_path)
    slim = tmp_path / "model_slim.pt"
    torch.save({k: v for k, v in ckpt.items() if k != "optimizer_state_dict"}, slim)
    env_cfg = make_loco_cfg(ENVS, clean=False)
    trainer = Trainer(task, env_cfg, task.agent_cfg(), task.make_env(env_cfg), tmp_path / "run", device="cpu", resume=slim)
    assert trainer.start_iteration == ITERS
    for key, value in ckpt["critic_state_dict"].items():
        torch.testing.assert_close(trainer.alg.save()["critic_state_dict"][key], value)


@pytest.mark.parametrize("spread", [True, False])
def test_training_spreads_the_episode_clocks_once(spread, tmp_path, make_loco_cfg):
    """A fresh env steps every world in lock-step from its spawn; training starts each episode clock at a random step
    (agent.random_episode_starts), once per trainer, so that the first batches span every phase of an episode."""
    task = get_task("loco")
    env_cfg = make_loco_cfg(ENVS, clean=True)
    agent_cfg = task.agent_cfg()
    agent_cfg.random_episode_starts = spread
    env = task.make_env(env_cfg)
    trainer = Trainer(task, env_cfg, agent_cfg, env, tmp_path, device="cpu")
    trainer.train(1, verbose=False)
    clocks = env.episode_length_buf.clone()
    if spread:
        assert len(set(clocks.tolist())) >= ENVS // 2
        assert int(clocks.max()) - int(clocks.min()) > env.max_episode_length // 4
    else:
        assert len(set(clocks.tolist())) <= 2  # all at STEPS, or just reset after a fall
    trainer.train(1, verbose=False)  # a later call continues the clocks: no second spread
    moved = env.episode_length_buf - clocks
    assert bool(((moved == STEPS) | (env.episode_length_buf < STEPS)).all())


def test_check_compatible(checkpoint_path, make_loco_cfg):
    task = get_task("loco")
    infos = load_checkpoint(checkpoint_path)["infos"]
    env_cfg = make_loco_cfg(4, clean=True)
    expected = checkpoint_infos(task, env_cfg, task.agent_cfg(), task.make_env(env_cfg))
    check_compatible(infos, expected, checkpoint_path)  # same task: fine
    check_compatible(infos, dict(expected, task="loco-stage2"), checkpoint_path)  # same family: fine
    with pytest.raises(ReasanError, match="obs sizes"):
        check_compatible(dict(infos, obs_dims={"actor": 48, "critic": 88}), expected, checkpoint_path)
    with pytest.raises(ReasanError, match="actions"):
        check_compatible(dict(infos, num_actions=8), expected, checkpoint_path)
    with pytest.raises(ReasanError, match="family 'nav'"):
        check_compatible(dict(infos, family="nav", task="nav"), expected, checkpoint_path)


def test_save_atomic_writes_and_keeps_old_file_on_failure(tmp_path):
    path = tmp_path / "sub" / "model_1.pt"
    save_atomic({"a": torch.ones(3)}, path)
    assert torch.load(path)["a"].sum() == 3
    assert [p.name for p in path.parent.iterdir()] == ["model_1.pt"]
    with pytest.raises(Exception):
        save_atomic({"a": lambda: None}, path)  # unpicklable: torch.save fails mid-write
    assert torch.load(path)["a"].sum() == 3  # the previous checkpoint survived intact


def test_latest_checkpoint_lookup(tmp_path):
    for it in (2, 10, 9):
        save_atomic({"iter": it}, tmp_path / f"model_{it}.pt")
    (tmp_path / "model_99.pt.tmp").write_bytes(b"partial")
    (tmp_path / "model_final.pt").write_bytes(b"x")
    assert latest_checkpoint(tmp_path).name == "model_10.pt"  # numeric, not lexicographic; .tmp ignored
    assert latest_checkpoint(tmp_path / "model_2.pt").name == "model_2.pt"
    with pytest.raises(ReasanError, match="does not exist"):
        latest_checkpoint(tmp_path / "missing")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ReasanError, match="no model_<iteration>.pt"):
        latest_checkpoint(empty)


def test_load_checkpoint_rejects_foreign_files(tmp_path):
    foreign = tmp_path / "foreign.pt"
    torch.save({"state_dict": {"w": torch.zeros(2)}}, foreign)
    with pytest.raises(ReasanError, match="not a reasan-train checkpoint"):
        load_checkpoint(foreign)
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a torch file at all")
    with pytest.raises(ReasanError, match="cannot read checkpoint"):
        load_checkpoint(garbage)


def test_log_line_shows_a_dash_until_an_episode_ends(tmp_path, capsys):
    """It printed 'reward nan | ep_len nan' until the first episode ended."""
    from reasan.cli.train import main

    main(["loco", "--num-envs", "4", "--max-iterations", "1", "--run-dir", str(tmp_path / "run"), "--device", "cpu",
          "--set", "agent.num_steps_per_env=2", "--set", "env.num_threads=1"])  # 2 steps: no 20 s episode ends
    line = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("it 1/1"))
    assert "reward        - | ep_len      - |" in line and "nan" not in line


def test_fused_adam_takes_the_same_steps():
    from reasan.train.runner import fused_adam

    torch.manual_seed(0)
    plain_params = [torch.nn.Parameter(torch.randn(4, 3)), torch.nn.Parameter(torch.randn(3))]
    fused_params = [torch.nn.Parameter(p.detach().clone()) for p in plain_params]
    plain = torch.optim.Adam(plain_params, lr=3e-3, betas=(0.8, 0.99))
    fused = fused_adam(torch.optim.Adam(fused_params, lr=3e-3, betas=(0.8, 0.99)))
    assert fused.defaults["fused"] and fused.defaults["betas"] == (0.8, 0.99)
    for _ in range(3):
        for params, opt in ((plain_params, plain), (fused_params, fused)):
            opt.zero_grad()
            (params[0].sum(dim=0) * params[1]).square().sum().backward()
            opt.step()
    for a, b in zip(plain_params, fused_params):
        torch.testing.assert_close(a, b)
