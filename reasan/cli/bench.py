"""reasan-bench sim: env-steps/s of the loco task (physics only, + policy inference, + PPO training)."""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import torch

from reasan.cli import user_errors
from reasan.errors import ReasanError

TARGETS = ("sim",)


def _rate(fn, steps: int, num_envs: int) -> float:
    fn()  # warm-up: first call allocates and, on warp, compiles
    start = time.perf_counter()
    for _ in range(steps):
        fn()
    return steps * num_envs / (time.perf_counter() - start)


def bench_sim(num_envs: int, backend: str | None, device: str, steps: int, threads: int, train_iterations: int) -> dict:
    from reasan.robots.go2 import go2
    from reasan.tasks.loco import LocoEnv, LocoEnvCfg
    from reasan.tasks.registry import get_task
    from reasan.train.runner import Trainer

    cfg = LocoEnvCfg(num_envs=num_envs, backend=backend, num_threads=threads)
    env = LocoEnv(cfg)
    targets = env.default_joint_pos.expand(num_envs, -1).clone()
    def physics_step():
        with env.sim.env_step_context():
            env.sim.step(targets, go2.DECIMATION, cfg.contact_history_substeps)

    physics = _rate(physics_step, steps, num_envs)

    task = get_task("loco")
    agent = task.agent_cfg()
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(task, cfg, agent, env, Path(tmp), device=device)
        policy = trainer.runner.get_inference_policy(device)
        obs = env.get_observations().to(device)

        def act_step():
            nonlocal obs
            with torch.inference_mode():
                actions = policy(obs)
            obs = env.step(actions.to(env.device))[0].to(device)

        inference = _rate(act_step, steps, num_envs)
        if device.startswith("cuda"):
            torch.cuda.reset_peak_memory_stats()
        trainer.train(1, verbose=False)  # warm-up iteration
        start = time.perf_counter()
        trainer.train(train_iterations, verbose=False)
        training = train_iterations * agent.num_steps_per_env * num_envs / (time.perf_counter() - start)
    peak_gb = torch.cuda.max_memory_allocated() / 2**30 if device.startswith("cuda") else float("nan")
    return {"num_envs": num_envs, "backend": env.sim.backend, "threads": getattr(env.sim, "num_threads", 0),
            "physics": physics, "inference": inference, "training": training, "peak_gpu_gb": peak_gb}


@user_errors
def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="reasan-bench", description=__doc__)
    p.add_argument("target", help=f"one of: {', '.join(TARGETS)}")
    p.add_argument("--backend", default=None, help="sim backend (default: the fastest available)")
    p.add_argument("--device", default=None, help="learner device (default: cuda if available, else cpu)")
    p.add_argument("--num-envs", type=int, nargs="+", default=[16, 64, 256])
    p.add_argument("--steps", type=int, default=50, help="policy steps per measurement")
    p.add_argument("--threads", type=int, default=0, help="cpu backend threads (0 = all cores)")
    p.add_argument("--train-iterations", type=int, default=2)
    args = p.parse_args(argv)
    if args.target not in TARGETS:
        raise ReasanError(f"unknown benchmark {args.target!r}; valid: {', '.join(TARGETS)}")
    device = args.device or ("cuda" if torch.cuda.is_available() else "cpu")
    cpu = f"{os.cpu_count()} cores ({platform.processor() or platform.machine()})"
    gpu = torch.cuda.get_device_name() if device.startswith("cuda") else "none"
    print(f"loco task, policy step = 4 physics substeps of 5 ms; CPU: {cpu}; GPU: {gpu}; learner on {device}")
    print(f"{'envs':>6} {'backend':>8} {'threads':>8} {'physics':>12} {'+inference':>12} {'+training':>12} {'peak GPU GB':>12}")
    for n in args.num_envs:
        r = bench_sim(n, args.backend, device, args.steps, args.threads, args.train_iterations)
        print(f"{r['num_envs']:>6} {r['backend']:>8} {r['threads']:>8} {r['physics']:>12,.0f} {r['inference']:>12,.0f} "
              f"{r['training']:>12,.0f} {r['peak_gpu_gb']:>12.2f}", flush=True)
    print("figures are env-steps/s (one env-step = one 50 Hz policy step of one robot)")


if __name__ == "__main__":
    main()
