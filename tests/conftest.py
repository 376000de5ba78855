"""Shared fixtures: one tiny real training run (16 envs, 3 PPO iterations) and its ONNX export.

The expensive steps happen once per session. Torch is pinned to one thread: this machine has two cores
and OpenMP oversubscription makes the LSTM update ~100x slower when another process is busy.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported (reasan/__init__ may not run first)

import pytest
import torch

torch.set_num_threads(1)

TRAIN_ITERATIONS = 3
TRAIN_ENVS = 16


@pytest.fixture(scope="session", autouse=True)
def _scratch_cwd(tmp_path_factory):
    """Run the session from a scratch folder: a CLI without --run-dir would write runs/, which does not belong
    in the repo."""
    old = os.getcwd()
    os.chdir(tmp_path_factory.mktemp("cwd"))
    yield
    os.chdir(old)


@pytest.fixture(scope="session")
def trained_run(tmp_path_factory):
    """Run folder of `reasan-train loco --num-envs 16 --max-iterations 3` (checkpoint model_2.pt)."""
    from reasan.cli.train import main

    run = tmp_path_factory.mktemp("train") / "run"
    main(["loco", "--num-envs", str(TRAIN_ENVS), "--max-iterations", str(TRAIN_ITERATIONS),
          "--run-dir", str(run), "--device", "cpu", "--set", "env.num_threads=1"])
    return run


@pytest.fixture(scope="session")
def exported(trained_run, tmp_path_factory):
    """Output folder of `reasan-export RUN --out DIR` (policy.onnx, policy.pt, export.json)."""
    from reasan.cli.export import main

    out = tmp_path_factory.mktemp("export") / "loco"
    main([str(trained_run), "--out", str(out)])
    return out


@pytest.fixture(scope="session")
def checkpoint_path(trained_run):
    from reasan.train.checkpoint import latest_checkpoint

    return latest_checkpoint(trained_run)


def small_loco_cfg(num_envs: int = 4, clean: bool = True, seed: int = 0):
    """A LocoEnvCfg for tests: few envs, one sim thread, optionally no noise and no domain randomisation."""
    from reasan.tasks.loco_cfg import LocoEnvCfg

    cfg = LocoEnvCfg(num_envs=num_envs, seed=seed, backend="cpu", num_threads=1)
    if clean:
        cfg.noise.enabled = False
        cfg.domain_rand.enabled = False
    return cfg


@pytest.fixture
def make_loco_cfg():
    """Factory fixture for small_loco_cfg."""
    return small_loco_cfg


@pytest.fixture
def cli_error(capsys):
    """``cli_error(main, argv)``: run a CLI's main expecting exit code 2 and exactly one 'error: ...' line on
    stderr; returns that line."""

    def run(main, argv) -> str:
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error: "), err
        return err[0]

    return run


TINY_OBS_DIMS = {
    "loco": {"actor": 45, "critic": 88},
    "shield": {"proprio": 12, "priv": 6, "rays": 180, "critic_rays": 540},
    "nav": {"proprio": 11, "priv": 5, "rays": 180, "critic_rays": 540},
}
"""Observation group sizes of each family, as its env reports them in ``obs_dims``."""


def tiny_agent_cfg(family: str):
    """An agent config of the family's type with tiny networks (fast to build and run in tests)."""
    from reasan.policies.agent import AgentCfg, RayAgentCfg, RayEncoderCfg, RecurrentModelCfg

    model = RecurrentModelCfg(rnn_hidden_dim=16, hidden_dims=(32, 16))
    if family == "loco":
        return AgentCfg(model=model)
    rays = RayEncoderCfg(conv_channels=(2, 2, 2), mlp_dims=(16,), out_dim=8)
    return RayAgentCfg(model=model, actor_rays=rays, critic_rays=rays)


def write_tiny_policy(path, family: str, env_cfg: dict, seed: int = 0, iteration: int = 1, agent=None,
                      weight_noise: float = 0.0):
    """Write a checkpoint as reasan-train does (``model_<it>.pt``; the same layout serves as an exported
    ``policy.pt``) holding random actor weights of a tiny agent. ``weight_noise`` adds N(0, noise^2) to every
    weight, so that every input visibly moves the output."""
    from reasan import config
    from reasan.policies.runners import build_actor

    agent = agent or tiny_agent_cfg(family)
    infos = {"reasan": 1, "task": family, "family": family, "env_cfg": env_cfg, "agent_cfg": config.to_dict(agent),
             "obs_dims": TINY_OBS_DIMS[family], "num_actions": 12 if family == "loco" else 3,
             "total_env_steps": 0, "train_seconds": 0.0, "env_state": {}}
    torch.manual_seed(seed)
    actor = build_actor(infos, None)
    with torch.no_grad():
        for p in actor.parameters():
            p.add_(weight_noise * torch.randn_like(p))
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"actor_state_dict": actor.state_dict(), "iter": iteration, "infos": infos}, path)
    return path


@pytest.fixture(scope="session")
def tiny_policy():
    """``tiny_policy(path, family, env_cfg, seed=0, iteration=1, agent=None, weight_noise=0.0)``: see
    write_tiny_policy."""
    return write_tiny_policy


@pytest.fixture(scope="session")
def tiny_agent():
    """``tiny_agent(family)``: see tiny_agent_cfg."""
    return tiny_agent_cfg
