"""reasan-bench sim|shield|raycast: env-steps/s of the loco task (physics only, + policy inference, + PPO
training), of the shield task in both fidelities, and ray-casting ms per call. Clocks are read only after
the device has finished its queued work."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import torch


def _sync() -> None:
    """Wait for queued GPU work, so that the clock reads finished work (kernels launch asynchronously)."""
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        torch.cuda.synchronize()


def _rate(fn, steps: int, num_envs: int) -> float:
    fn()  # warm-up: first call allocates and, on warp, compiles
    _sync()
    start = time.perf_counter()
    for _ in range(steps):
        fn()
    _sync()
    return steps * num_envs / (time.perf_counter() - start)


def _policy_rates(task_name: str, env_cfg, env, device: str, steps: int, train_iterations: int) -> tuple[float, float]:
    """env-steps/s of (env + policy inference) and of PPO training (collection + update) with a fresh policy."""
    from reasan.tasks.registry import get_task
    from reasan.train.runner import Trainer

    task = get_task(task_name)
    agent = task.agent_cfg()
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(task, env_cfg, agent, env, Path(tmp), device=device)
        policy = trainer.runner.get_inference_policy(device)
        obs = env.get_observations().to(device)

        def act_step():
            nonlocal obs
            with torch.inference_mode():
                actions = policy(obs)
            obs = env.step(actions.to(env.device))[0].to(device)

        inference = _rate(act_step, steps, env.num_envs)
        if device.startswith("cuda"):
            torch.cuda.reset_peak_memory_stats()
        trainer.train(1, verbose=False)  # warm-up iteration
        _sync()
        start = time.perf_counter()
        trainer.train(train_iterations, verbose=False)
        _sync()
        training = train_iterations * agent.num_steps_per_env * env.num_envs / (time.perf_counter() - start)
    return inference, training


def bench_sim(num_envs: int, backend: str | None, device: str, steps: int, threads: int, train_iterations: int) -> dict:
    from reasan.robots.go2 import go2
    from reasan.tasks.loco import LocoEnv
    from reasan.tasks.loco_cfg import LocoEnvCfg

    cfg = LocoEnvCfg(num_envs=num_envs, backend=backend, num_threads=threads)
    env = LocoEnv(cfg)
    targets = env.default_joint_pos.expand(num_envs, -1).clone()
    def physics_step():
        with env.sim.env_step_context():
            env.sim.step(targets, go2.DECIMATION, cfg.contact_history_substeps)

    physics = _rate(physics_step, steps, num_envs)

    inference, training = _policy_rates("loco", cfg, env, device, steps, train_iterations)
    peak_gb = torch.cuda.max_memory_allocated() / 2**30 if device.startswith("cuda") else float("nan")
    return {"num_envs": num_envs, "backend": env.sim.backend, "threads": getattr(env.sim, "num_threads", 0),
            "physics": physics, "inference": inference, "training": training, "peak_gpu_gb": peak_gb}


def bench_shield(num_envs: int, fidelity: str, backend: str | None, device: str, steps: int,
                 train_iterations: int) -> dict:
    """Shield task env-steps/s in one fidelity: env alone (pass-through commands; physics includes the frozen
    loco policy), + shield policy inference, + PPO training."""
    from reasan.tasks.shield import ShieldEnv, ShieldEnvCfg

    cfg = ShieldEnvCfg(num_envs=num_envs, fidelity=fidelity, stage=2, backend=backend,
                       sim_device="cuda" if device.startswith("cuda") else "cpu")
    cfg.curriculum.fixed_level = 9  # 3 moving obstacles: the costliest scene
    env = ShieldEnv(cfg)
    env_rate = _rate(lambda: env.step(env.commands.clone()), steps, num_envs)
    inference, training = _policy_rates("shield-stage2", cfg, env, device, steps, train_iterations)
    peak_gb = torch.cuda.max_memory_allocated() / 2**30 if device.startswith("cuda") else float("nan")
    return {"num_envs": num_envs, "fidelity": fidelity, "backend": env.sim.backend, "env": env_rate,
            "inference": inference, "training": training, "peak_gpu_gb": peak_gb}


def _ms_per_call(fn, repeats: int = 5, warmup=None) -> float:
    (warmup or fn)()  # first call compiles the kernels; a cheaper warm-up may stand in for it
    _sync()
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    _sync()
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
                                        reference_w=base))
    dirs = directions_sensor_frame(torch.as_tensor(pattern_frame(cached_pattern(), 1))).to(device)
    lidar = _ms_per_call(lambda: cast_lidar(base, quat, MOUNT_POS_BASE_M, dirs, kind, center, half, yaw, height))
    ranges = cast_lidar(base, quat, MOUNT_POS_BASE_M, dirs, kind, center, half, yaw, height)
    mount = torch.tensor(MOUNT_POS_BASE_M, device=device)

    def binning():
        points, valid = hit_points_base(mount, dirs[None].expand(n, -1, -1), ranges)
        return bin_points(points, valid)

    return {"num_worlds": n, "fan_ms": fan, "lidar_ms": lidar, "binning_ms": _ms_per_call(binning)}


def bench_raycast_maze(num_worlds: int, device: str) -> dict:
    """ms per call in 40 x 40 mazes (~780 wall boxes a world), robots at their spawn cells: the fan (3 layers x 180
    rays) and one LiDAR frame (6000 rays) by the primitive loop over every slot, by the culled primitive kernels
    (obstacles within CULL_M = 3.6 m, their selection included, as the evaluation casts them) and by the BVH (full
    range: capping it at CULL_M changes nothing measurable); and the BVH build, s."""
    from reasan.raycast.bvh import StaticBvh, cast_fan_bvh, cast_lidar_bvh
    from reasan.raycast.culled import cast_gt_fan, cast_lidar_culled, obstacles_within
    from reasan.raycast.fan import cast_fan, fan_origins_w
    from reasan.raycast.lidar import cast_lidar
    from reasan.raycast.lidar_pattern import MOUNT_POS_BASE_M, cached_pattern, directions_sensor_frame, pattern_frame
    from reasan.scene.layouts import maze_layout

    layout, spawn, _, _ = maze_layout(num_worlds, seed=0)
    lay = layout.to(device)
    n, k = num_worlds, layout.max_obstacles
    yaw = (torch.rand(n, generator=torch.Generator().manual_seed(0)) * 6.28).to(device)
    base = torch.cat([spawn, torch.full((n, 1), 0.3)], dim=1).to(device)
    zero = torch.zeros_like(yaw)
    quat = torch.stack([torch.cos(yaw / 2), zero, zero, torch.sin(yaw / 2)], dim=1)
    mount = MOUNT_POS_BASE_M
    sensor = base + torch.stack([mount[0] * torch.cos(yaw), mount[0] * torch.sin(yaw), zero + mount[2]], dim=1)
    dirs = directions_sensor_frame(torch.as_tensor(pattern_frame(cached_pattern(), 1))).to(device)
    dirs_n = dirs[None].expand(n, -1, -1).contiguous()
    origins = fan_origins_w(base, yaw)
    kind, vel = lay.kind.int(), torch.zeros(n, k, 2, device=device)
    _sync()
    start = time.perf_counter()
    bvh = StaticBvh.from_layout(layout, device)
    _sync()
    build_s = time.perf_counter() - start
    geoms = lambda w: (kind[w], lay.center_xy_m[w], lay.half_extent_m[w], lay.yaw_rad[w], lay.height_m[w])  # noqa: E731
    every = slice(None)
    # the loop over ~800 slots takes seconds a call on the CPU: compile on one world, then time one call
    fan_loop = lambda w: cast_fan(origins[w], yaw[w], *geoms(w), vel[w], reference_w=base[w])  # noqa: E731
    lidar_loop = lambda w: cast_lidar(base[w], quat[w], mount, dirs, *geoms(w))  # noqa: E731
    repeats = 1 if device == "cpu" else 5
    return {
        "num_worlds": n, "boxes_per_world": float(layout.active.sum(dim=1).float().mean()), "bvh_build_s": build_s,
        "fan_loop_ms": _ms_per_call(lambda: fan_loop(every), repeats, warmup=lambda: fan_loop(slice(0, 1))),
        "fan_culled_ms": _ms_per_call(lambda: cast_gt_fan(origins[:, :1, :2], base, yaw,
                                                          obstacles_within(lay, base[:, :2]))),
        "fan_bvh_ms": _ms_per_call(lambda: cast_fan_bvh(origins, yaw, bvh, reference_w=base)),
        "lidar_loop_ms": _ms_per_call(lambda: lidar_loop(every), repeats, warmup=lambda: lidar_loop(slice(0, 1))),
        "lidar_culled_ms": _ms_per_call(lambda: cast_lidar_culled(sensor, base, quat, dirs_n,
                                                                  obstacles_within(lay, base[:, :2]))),
        "lidar_bvh_ms": _ms_per_call(lambda: cast_lidar_bvh(sensor, quat, dirs_n, bvh)),
    }
