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

TARGETS = ("sim", "raycast")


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


def _ms_per_call(fn, device: str, repeats: int = 5) -> float:
    fn()
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    return (time.perf_counter() - start) / repeats * 1e3


def bench_raycast(num_worlds: int, device: str, num_obstacles: int = 40) -> dict:
    """ms per call: the ray fan (3 layers x 180 rays), the LiDAR (6000 rays) and its grid binning."""
    from reasan.raycast.fan import cast_fan, fan_origins_w
    from reasan.raycast.lidar import cast_lidar
    from reasan.raycast.lidar_grid import bin_points, hit_points_base
    from reasan.raycast.lidar_pattern import MOUNT_POS_BASE_M, cached_pattern, directions_sensor_frame, pattern_frame

    gen = torch.Generator().manual_seed(0)
    rand = lambda *shape: torch.rand(*shape, generator=gen).to(device)  # noqa: E731
    n, k = num_worlds, num_obstacles
    kind = (rand(n, k) < 0.5).int()
    center, half = rand(n, k, 2) * 16.0 - 8.0, 0.1 + 0.4 * rand(n, k, 2)
    yaw, height, vel = rand(n, k) * 6.28, 0.5 + rand(n, k), rand(n, k, 2)
    base = torch.zeros(n, 3, device=device)
    base[:, 2] = 0.3
    quat = torch.zeros(n, 4, device=device)
    quat[:, 0] = 1.0
    origins = fan_origins_w(base, torch.zeros(n, device=device))
    fan = _ms_per_call(lambda: cast_fan(origins, torch.zeros(n, device=device), kind, center, half, yaw, height, vel,
                                        reference_w=base), device)
    dirs = directions_sensor_frame(torch.as_tensor(pattern_frame(cached_pattern(), 1))).to(device)
    lidar = _ms_per_call(lambda: cast_lidar(base, quat, MOUNT_POS_BASE_M, dirs, kind, center, half, yaw, height), device)
    ranges = cast_lidar(base, quat, MOUNT_POS_BASE_M, dirs, kind, center, half, yaw, height)
    mount = torch.tensor(MOUNT_POS_BASE_M, device=device)

    def binning():
        points, valid = hit_points_base(mount, dirs[None].expand(n, -1, -1), ranges)
        return bin_points(points, valid)

    return {"num_worlds": n, "fan_ms": fan, "lidar_ms": lidar, "binning_ms": _ms_per_call(binning, device)}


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
    p.add_argument("--num-worlds", type=int, nargs="+", default=None, help="raycast: worlds per call "
                                                                           "(default 4096 on cuda, 256 on cpu)")
    args = p.parse_args(argv)
    if args.target not in TARGETS:
        raise ReasanError(f"unknown benchmark {args.target!r}; valid: {', '.join(TARGETS)}")
    device = args.device or ("cuda" if torch.cuda.is_available() else "cpu")
    if args.target == "raycast":
        worlds = args.num_worlds or [4096 if device.startswith("cuda") else 256]
        print(f"ray casting on {device} ({torch.cuda.get_device_name() if device.startswith('cuda') else os.cpu_count()} "
              f"{'' if device.startswith('cuda') else 'cores'}), 40 obstacles per world; ms per call")
        print(f"{'worlds':>7} {'fan 540 rays':>13} {'lidar 6000 rays':>16} {'binning':>9}")
        for n in worlds:
            r = bench_raycast(n, device)
            print(f"{r['num_worlds']:>7} {r['fan_ms']:>13.2f} {r['lidar_ms']:>16.2f} {r['binning_ms']:>9.2f}", flush=True)
        return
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
