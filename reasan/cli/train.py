"""reasan-train <module>: train a task with rsl-rl PPO, resumable, logged to TensorBoard."""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import os
import signal
import subprocess
import sys
from pathlib import Path

import torch

from reasan import config
from reasan.cli import user_errors
from reasan.cli.outputs import add_version, check_output, check_positive
from reasan.devices import torch_device
from reasan.errors import ReasanError
from reasan.policies.agent import AgentCfg, agent_cfg_type
from reasan.tasks.registry import TASKS, get_task
from reasan.sim.batched import BACKENDS
from reasan.artifacts import policy_checkpoints
from reasan.train.checkpoint import latest_checkpoint, load_checkpoint


@dataclasses.dataclass
class TrainCfg:
    """What --set addresses: env.<field> and agent.<field>."""

    env: object
    agent: AgentCfg


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="reasan-train", description=__doc__)
    p.add_argument("task", help=f"one of: {', '.join(TASKS)}; also fit-response and estimator (see their --help)")
    p.add_argument("--device", default=None, help="torch device of the learner (default: cuda if available, else cpu)")
    p.add_argument("--backend", default=None, help="simulation backend: cpu (default without CUDA)")
    p.add_argument("--num-envs", type=int, default=None)
    p.add_argument("--max-iterations", type=int, default=None,
                   help="iterations to run (with --resume: this many more than the checkpoint's)")
    p.add_argument("--minutes", type=float, default=None, help="stop after this much wall-clock time (checkpoint saved)")
    p.add_argument("--resume", type=Path, default=None, help="run folder or checkpoint to continue from")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config field, e.g. env.rewards.alive=0.5 or agent.ppo.learning_rate=5e-4")
    p.add_argument("--run-dir", type=Path, default=None, help="where checkpoints and logs go (default runs/<task>-<time>)")
    p.add_argument("--gpus", type=int, default=1, help="train on this many GPUs of this host (one process each, "
                                                       "torchrun + NCCL, gradients all-reduced)")
    p.add_argument("--fidelity", choices=("kinematic", "physics"), default=None,
                   help="shield/nav: planar response model (fast pre-training) or the loco policy in MuJoCo")
    p.add_argument("--variant", default=None, help="shield: rea (default), stat (stage 1 only) or heu (Table I)")
    p.add_argument("--loco", type=Path, default=None, help="shield/nav: the frozen loco model (default models/loco)")
    p.add_argument("--shield", type=Path, default=None, help="nav: the frozen shield model (default models/shield)")
    p.add_argument("--list-keys", action="store_true", help="print every --set key with its default and exit")
    add_version(p)
    return p


def resolve_cfg(args) -> tuple[TrainCfg, Path | None]:
    task = get_task(args.task)
    cfg = TrainCfg(env=task.env_cfg(), agent=task.agent_cfg())
    resume_path = None
    if args.resume is not None:
        resume_path = latest_checkpoint(args.resume)
        infos = load_checkpoint(resume_path)["infos"]
        if infos["task"] == task.name:  # continue with the run's own config; the CLI overrides still apply
            cfg = TrainCfg(env=config.from_dict(type(cfg.env), infos["env_cfg"]),
                           agent=config.from_dict(agent_cfg_type(infos["agent_cfg"]), infos["agent_cfg"]))
    config.apply_overrides(cfg, args.overrides)
    if args.num_envs is not None:
        cfg.env.num_envs = args.num_envs
    if args.seed is not None:
        cfg.env.seed = args.seed
    if args.backend is not None:
        cfg.env.backend = args.backend
    if args.max_iterations is not None:
        cfg.agent.max_iterations = args.max_iterations
    for flag, key, value in (("--fidelity", "fidelity", args.fidelity), ("--variant", "variant", args.variant),
                             ("--loco", "loco_model", None if args.loco is None else str(args.loco)),
                             ("--shield", "shield_model", None if args.shield is None else str(args.shield))):
        if value is None:
            continue
        if not hasattr(cfg.env, key):
            raise ReasanError(f"{flag} does not apply to task {task.name!r}")
        setattr(cfg.env, key, value)
    return cfg, resume_path


def validate(cfg: TrainCfg, args) -> None:
    """Numbers that would fail deep inside training, checked before any work."""
    agent, ppo = cfg.agent, cfg.agent.ppo
    checks = (
        ("--num-envs / env.num_envs", cfg.env.num_envs, 1),
        ("--max-iterations / agent.max_iterations", agent.max_iterations, 1),
        ("agent.save_interval", agent.save_interval, 1),
        ("agent.num_steps_per_env", agent.num_steps_per_env, 1),
        ("agent.ppo.num_learning_epochs", ppo.num_learning_epochs, 1),
        ("agent.ppo.num_mini_batches", ppo.num_mini_batches, 1),
    )
    for name, value, low in checks:
        if value < low:
            raise ReasanError(f"{name} must be at least {low}, got {value}")
    if not ppo.learning_rate > 0.0:
        raise ReasanError(f"agent.ppo.learning_rate must be positive, got {ppo.learning_rate}")
    if args.minutes is not None and not args.minutes > 0.0:
        raise ReasanError(f"--minutes must be positive, got {args.minutes}")
    if hasattr(agent, "expert"):  # a distillation's expert: its names and numbers before any work
        from reasan.experts.distill import check_distill_cfg

        check_distill_cfg(agent)
    backend = getattr(cfg.env, "backend", None)
    if backend is not None and backend not in BACKENDS:
        raise ReasanError(f"unknown --backend {backend!r}; valid backends: {', '.join(BACKENDS)}")


def choose_run_dir(args, task_name: str, resume_path: Path | None) -> Path:
    """The run folder; one that already holds checkpoints is continued only with --resume, never overwritten."""
    if args.run_dir is not None:
        run_dir = args.run_dir
    elif resume_path is not None and args.resume.is_dir():
        run_dir = args.resume
    else:
        run_dir = Path("runs") / f"{task_name}-{datetime.datetime.now():%Y%m%d-%H%M%S}"
    existing = policy_checkpoints(run_dir) if run_dir.is_dir() else []
    resuming_here = resume_path is not None and run_dir.resolve() in (resume_path.resolve().parent, Path(args.resume).resolve())
    if existing and not resuming_here:
        raise ReasanError(f"run folder {str(run_dir)!r} already holds checkpoints ({existing[-1].name}); "
                          f"continue it with --resume {run_dir} or choose another --run-dir")
    if run_dir.exists() and not run_dir.is_dir():
        raise ReasanError(f"--run-dir {str(run_dir)!r} is a file; give a folder")
    return run_dir


def write_run_config(run_dir: Path, cfg: TrainCfg, argv: list[str], device: str) -> None:
    """config.json in the run folder: resolved config, command line, git revision, package versions."""
    import importlib.metadata as md
    import json

    def version(pkg: str) -> str | None:
        try:
            return md.version(pkg)
        except md.PackageNotFoundError:
            return None

    try:
        root = Path(__file__).resolve().parents[2]
        git = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10)
        revision = git.stdout.strip() or None
        dirty = bool(subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                    capture_output=True, text=True, timeout=10).stdout.strip()) if revision else None
    except (OSError, subprocess.SubprocessError):
        revision, dirty = None, None
    info = {"command": ["reasan-train", *argv], "device": device, "started": datetime.datetime.now().isoformat(timespec="seconds"),
            "git_revision": revision, "git_dirty": dirty,
            "versions": {p: version(p) for p in ("reasan", "torch", "rsl-rl-lib", "mujoco", "mujoco-warp", "warp-lang")},
            "env": config.to_dict(cfg.env), "agent": config.to_dict(cfg.agent)}
    run_dir.mkdir(parents=True, exist_ok=True)
    name = "config.json" if not (run_dir / "config.json").exists() else f"config-{datetime.datetime.now():%Y%m%d-%H%M%S}.json"
    (run_dir / name).write_text(json.dumps(info, indent=2) + "\n")


def launch_multi_gpu(gpus: int, argv: list[str]) -> None:
    """Re-run this command under torchrun with one process per GPU of this host."""
    if not torch.cuda.is_available() or torch.cuda.device_count() < gpus:
        found = torch.cuda.device_count() if torch.cuda.is_available() else 0
        raise ReasanError(f"--gpus {gpus} but {found} CUDA device(s) are visible; lower --gpus or see docs/scaling.md")
    rest, skip = [], False
    for item in argv:
        if skip:
            skip = False
        elif item == "--gpus":
            skip = True
        elif not item.startswith("--gpus="):
            rest.append(item)
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={gpus}",
           "-m", "reasan.cli.train", *rest]
    sys.exit(subprocess.call(cmd))


def _interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def fit_response_main(argv: list[str]) -> None:
    """reasan-train fit-response: fit the kinematic fidelity's velocity response of a loco model."""
    from reasan.tasks.response import fit_response

    p = argparse.ArgumentParser(prog="reasan-train fit-response", description=fit_response_main.__doc__)
    p.add_argument("--loco", type=Path, default=Path("models/loco"), help="loco model folder, checkpoint or run")
    p.add_argument("--out", type=Path, default=None, help="JSON to write (default <loco folder>/response.json, only "
                   "where none exists yet; give --out to replace one)")
    p.add_argument("--repeats", type=int, default=4, help="worlds per commanded value")
    p.add_argument("--seed", type=int, default=0)
    add_version(p)
    args = p.parse_args(argv)
    check_positive(repeats=args.repeats)
    out = args.out or (args.loco if args.loco.is_dir() else args.loco.parent) / "response.json"
    if args.out is None and out.exists():
        raise ReasanError(f"{str(out)!r} exists; pass --out {out} to replace it (or another path to keep it)")
    check_output(out, ".json", "--out")
    replaced = out.exists()
    model = fit_response(args.loco, repeats=args.repeats, seed=args.seed)
    model.save(out)
    names = ("v_x", "v_y", "w_z")
    for k, name in enumerate(names):
        print(f"{name}: rate {model.rate[k]:.3f}/step, noise {model.noise_std[k]:.3f}, steady state at the limits "
              f"{model.steady_state[k][0]:+.2f} .. {model.steady_state[k][-1]:+.2f}")
    print(f"{'replaced' if replaced else 'wrote'} {out}")


SUBCOMMANDS = {"fit-response": fit_response_main}


@user_errors
def main(argv=None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in SUBCOMMANDS:
        return SUBCOMMANDS[argv[0]](argv[1:])
    if argv and argv[0] == "estimator":
        from reasan.cli.estimator import estimator_main

        return estimator_main(argv[1:])
    if argv and argv[0] == "--list":
        for name, spec in TASKS.items():
            print(f"{name:<14} {spec.description}")
        print(f"{'fit-response':<14} fit the kinematic fidelity's velocity response of a loco model")
        print(f"{'estimator':<14} collect LiDAR data (--collect) or train the exteroceptive estimator")
        return
    args = build_parser().parse_args(argv)
    task = get_task(args.task)
    if args.list_keys:
        cfg = TrainCfg(env=task.env_cfg(), agent=task.agent_cfg())
        for key in config.flat_keys(cfg):
            value = cfg
            for part in key.split("."):
                value = getattr(value, part)
            print(f"{key} = {value!r}")
        return
    if args.gpus > 1:
        return launch_multi_gpu(args.gpus, argv)
    cfg, resume_path = resolve_cfg(args)
    validate(cfg, args)
    device = str(torch_device(args.device or ("cuda" if torch.cuda.is_available() else "cpu")))
    rank, local_rank = int(os.getenv("RANK", "0")), int(os.getenv("LOCAL_RANK", "0"))
    if int(os.getenv("WORLD_SIZE", "1")) > 1:  # one process per GPU (torchrun); seeds differ per rank
        if device.startswith("cuda"):
            device = f"cuda:{local_rank}"
            cfg.env.sim_device = device
        cfg.env.seed += rank
    torch.manual_seed(cfg.env.seed)
    run_dir = choose_run_dir(args, task.name, resume_path)
    env = task.make_env(cfg.env)
    from reasan.train.runner import Trainer

    trainer = Trainer(task, cfg.env, cfg.agent, env, run_dir, device=device, resume=resume_path)
    if rank == 0:
        write_run_config(run_dir, cfg, argv, device)
    if rank == 0:
        print(f"training {task.name} with {env.num_envs} envs per process on {env.sim.backend} physics, learner on "
              f"{device}, {trainer.world_size} process(es); logs and checkpoints in {run_dir}")
    previous = signal.signal(signal.SIGTERM, _interrupt)  # a killed job saves its last iteration, like Ctrl-C
    try:
        trainer.train(cfg.agent.max_iterations, max_minutes=args.minutes)
    except KeyboardInterrupt:
        if trainer.last_saved is not None:
            it, path = trainer.last_saved
            print(f"interrupted; saved {path} (after {it + 1} iterations)", file=sys.stderr)
        else:
            print("interrupted before the first iteration completed; nothing was saved", file=sys.stderr)
        sys.exit(130)
    finally:
        signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    main()
