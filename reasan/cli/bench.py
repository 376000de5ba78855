"""reasan-bench sim|shield|raycast|pipeline: env-steps/s of the loco task (physics only, + policy inference, + PPO
training) and of the shield task in both fidelities; ray-casting ms per call; deployed-pipeline latency per 50 Hz tick and module on one CPU core."""

from __future__ import annotations

import argparse
import math
import os
import platform
import tempfile
import time
from pathlib import Path

import torch

from reasan.cli import user_errors
from reasan.cli.outputs import add_version, check_output, check_positive, write_json
from reasan.devices import torch_device
from reasan.errors import ReasanError
from reasan.sim.batched import BACKENDS

TARGETS = ("sim", "shield", "raycast", "pipeline")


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
    from reasan.tasks.loco import LocoEnv, LocoEnvCfg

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


def _ms_per_call(fn, repeats: int = 5) -> float:
    fn()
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


PIPELINE_OBS_DIMS = {
    "loco": {"actor": 45, "critic": 88},
    "shield": {"proprio": 12, "priv": 6, "rays": 180, "critic_rays": 540},
    "nav": {"proprio": 11, "priv": 5, "rays": 180, "critic_rays": 540},
}
PIPELINE_NUM_ACTIONS = {"loco": 12, "shield": 3, "nav": 3}


def random_policy_onnx(family: str, path: Path, env_cfg: dict | None = None, seed: int = 0) -> Path:
    """A random-weight actor of the release's size (default agent config) exported with full metadata;
    ``env_cfg`` names its lower modules (loco_model, shield_model)."""
    from reasan import config
    from reasan.deploy.export import export_onnx
    from reasan.deploy.metadata import ROBOT_METADATA
    from reasan.deploy.policy import build_actor
    from reasan.policies.agent import AgentCfg, RayAgentCfg

    agent = AgentCfg() if family == "loco" else RayAgentCfg()
    infos = {"reasan": 1, "task": family, "family": family, "env_cfg": env_cfg or {}, "agent_cfg": config.to_dict(agent),
             "obs_dims": PIPELINE_OBS_DIMS[family], "num_actions": PIPELINE_NUM_ACTIONS[family]}
    torch.manual_seed(seed)
    actor = build_actor(infos, None)
    obs_dim = 45 if family == "loco" else PIPELINE_OBS_DIMS[family]["proprio"] + 180
    metadata = {"task": family, "family": family, "iteration": 0, "obs_dim": obs_dim,
                "num_actions": infos["num_actions"], "rnn_hidden_dim": agent.model.rnn_hidden_dim,
                "random_weights": True, **ROBOT_METADATA[family](infos)}
    path.parent.mkdir(parents=True, exist_ok=True)
    export_onnx(actor, path, metadata)
    return path


def random_estimator_onnx(path: Path, variant: str = "main") -> Path:
    """reasan.estimator's network (random weights) exported as estimator.onnx with its metadata."""
    from reasan.estimator.export import estimator_metadata, export_onnx
    from reasan.estimator.model import build_estimator

    torch.manual_seed(0)
    path.parent.mkdir(parents=True, exist_ok=True)
    metadata = {**estimator_metadata(variant, 0, None), "random_weights": True}
    export_onnx(build_estimator(variant), path, metadata)
    return path


def _pipeline_models(models_dir: Path, tmp: Path) -> tuple[dict[str, Path], dict[str, str]]:
    """Each module's ONNX: the one in models_dir where it exists, else a random-weight one in tmp."""
    from reasan.deploy.pipeline import ESTIMATOR_FILE, POLICY_FILE

    paths, sources = {}, {}
    for module in ("loco", "shield", "nav"):
        shipped = models_dir / module / POLICY_FILE
        if shipped.is_file():
            paths[module], sources[module] = shipped, str(shipped)
            continue
        lower = {f"{m}_model": str(paths[m].parent) for m in ("loco", "shield") if m in paths and m != module}
        paths[module] = random_policy_onnx(module, tmp / module / POLICY_FILE, lower)
        sources[module] = "random weights (temp)"
    shipped = models_dir / "estimator" / ESTIMATOR_FILE
    if shipped.is_file():
        paths["estimator"], sources["estimator"] = shipped, str(shipped)
    else:
        paths["estimator"] = random_estimator_onnx(tmp / "estimator" / ESTIMATOR_FILE)
        sources["estimator"] = "random weights (temp)"
    return paths, sources


def bench_pipeline(models_dir: Path, ticks: int, warmup: int, cpu: int | None) -> dict:
    """ms per 50 Hz tick of each module and of four chains, ONNX Runtime with one thread, pinned to one core."""
    import numpy as np
    import onnxruntime as ort

    from reasan.deploy.pipeline import Pipeline, Sensors

    allowed = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    core = cpu if cpu is not None else (allowed[-1] if allowed else None)
    if core is not None and allowed and core not in allowed:
        raise ReasanError(f"--cpu {core} is not available to this process; allowed cores: {allowed}")
    rng = np.random.default_rng(0)
    sensors = [Sensors(gyro=rng.normal(0, 0.5, 3), gravity=np.array([0.0, 0.0, -1.0]) + rng.normal(0, 0.05, 3),
                       joint_pos=rng.normal(0, 0.3, 12), joint_vel=rng.normal(0, 2, 12), rays=rng.uniform(0, 1, 180),
                       lidar_grid=rng.uniform(0, 3, (30, 180)), goal=rng.normal(0, 4, 2), command=rng.uniform(-1, 1, 3))
               for _ in range(16)]
    with tempfile.TemporaryDirectory() as tmp:
        paths, sources = _pipeline_models(Path(models_dir), Path(tmp))
        chains = {
            "loco": dict(loco=paths["loco"]),
            "shield+loco (GT rays)": dict(loco=paths["loco"], shield=paths["shield"]),
            "nav+shield+loco (GT rays)": dict(loco=paths["loco"], shield=paths["shield"], nav=paths["nav"]),
            "estimator+nav+shield+loco": dict(loco=paths["loco"], shield=paths["shield"], nav=paths["nav"],
                                              estimator=paths["estimator"]),
        }
        if core is not None:
            os.sched_setaffinity(0, {core})
        try:
            results, module_ms = {}, {}
            for name, kwargs in chains.items():
                pipe = Pipeline(num_threads=1, **kwargs)
                for i in range(warmup):
                    pipe.tick(sensors[i % len(sensors)])
                total, per_module = [], {}
                for i in range(ticks):
                    start = time.perf_counter()
                    out = pipe.tick(sensors[i % len(sensors)])
                    total.append((time.perf_counter() - start) * 1e3)
                    for m, ms in out.timings_ms.items():
                        per_module.setdefault(m, []).append(ms)
                results[name] = total
                module_ms = per_module  # the last chain runs every module
        finally:
            if allowed:
                os.sched_setaffinity(0, set(allowed))
    stats = lambda xs: {"median_ms": float(np.median(xs)), "p99_ms": float(np.percentile(xs, 99))}  # noqa: E731
    return {
        "cpu": f"core {core} of {len(allowed) or os.cpu_count()} ({platform.processor() or platform.machine()})",
        "onnxruntime": ort.__version__, "intra_op_threads": 1, "ticks": ticks, "warmup": warmup,
        "modules": {m: {"model": sources[m], **stats(module_ms[m])} for m in ("estimator", "nav", "shield", "loco")},
        "chains": {name: stats(xs) for name, xs in results.items()},
    }


def print_pipeline(r: dict) -> None:
    print(f"pipeline latency per 50 Hz tick: ONNX Runtime {r['onnxruntime']}, 1 intra-op thread, pinned to {r['cpu']}; "
          f"{r['ticks']} ticks after {r['warmup']} warm-up")
    print(f"{'module / chain':<32} {'median ms':>10} {'p99 ms':>8}  model")
    for m, s in r["modules"].items():
        print(f"{m:<32} {s['median_ms']:>10.3f} {s['p99_ms']:>8.3f}  {s['model']}")
    for name, s in r["chains"].items():
        print(f"{'chain ' + name:<32} {s['median_ms']:>10.3f} {s['p99_ms']:>8.3f}")
    print("module rows: the module's inference inside the full chain; chain rows: a whole tick "
          "(observation building, checks and every module)")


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
    p.add_argument("--fidelity", nargs="+", default=["kinematic", "physics"], help="shield: fidelities to measure")
    p.add_argument("--num-worlds", type=int, nargs="+", default=None, help="raycast: worlds per call "
                                                                           "(default 4096 on cuda, 256 on cpu)")
    p.add_argument("--models-dir", type=Path, default=Path("models"), help="pipeline: folder of exported modules "
                   "(missing ones are replaced by random-weight models)")
    p.add_argument("--ticks", type=int, default=500, help="pipeline: timed ticks per chain")
    p.add_argument("--warmup", type=int, default=50, help="pipeline: untimed ticks first")
    p.add_argument("--cpu", type=int, default=None, help="pipeline: core to pin to (default: the last allowed one)")
    p.add_argument("--out", type=Path, default=None, help="pipeline: also write the figures to this JSON file")
    add_version(p)
    args = p.parse_args(argv)
    if args.target not in TARGETS:
        raise ReasanError(f"unknown benchmark {args.target!r}; valid: {', '.join(TARGETS)}")
    check_output(args.out, ".json", "--out")
    check_positive(steps=args.steps, train_iterations=args.train_iterations)
    for flag, counts in (("--num-envs", args.num_envs), ("--num-worlds", args.num_worlds or [])):
        if any(n < 1 for n in counts):
            raise ReasanError(f"{flag} counts must be at least 1, got {counts}")
    if args.backend is not None and args.backend not in BACKENDS:
        raise ReasanError(f"unknown --backend {args.backend!r}; valid backends: {', '.join(BACKENDS)}")
    if args.target == "pipeline":
        if args.ticks < 1 or args.warmup < 0:
            raise ReasanError("--ticks must be at least 1 and --warmup at least 0")
        r = bench_pipeline(args.models_dir, args.ticks, args.warmup, args.cpu)
        print_pipeline(r)
        if args.out is not None:
            write_json(args.out, r)
            print(f"wrote {args.out}")
        return
    device = str(torch_device(args.device or ("cuda" if torch.cuda.is_available() else "cpu")))
    if args.target == "raycast":
        worlds = args.num_worlds or [4096 if device.startswith("cuda") else 256]
        print(f"ray casting on {device} ({torch.cuda.get_device_name() if device.startswith('cuda') else os.cpu_count()} "
              f"{'' if device.startswith('cuda') else 'cores'}), 40 obstacles per world; ms per call")
        print(f"{'worlds':>7} {'fan 540 rays':>13} {'lidar 6000 rays':>16} {'binning':>9}")
        rows = 0
        for n in worlds:
            r = bench_raycast(n, device)
            figures = (r["fan_ms"], r["lidar_ms"], r["binning_ms"])
            if not all(math.isfinite(v) and v > 0.0 for v in figures):
                raise ReasanError(f"raycast benchmark on {device} with {n} worlds gave no valid timing {figures}")
            print(f"{r['num_worlds']:>7} {r['fan_ms']:>13.2f} {r['lidar_ms']:>16.2f} {r['binning_ms']:>9.2f}", flush=True)
            rows += 1
        if rows == 0:
            raise ReasanError("raycast benchmark measured nothing; give --num-worlds one or more positive counts")
        return
    cpu = f"{os.cpu_count()} cores ({platform.processor() or platform.machine()})"
    gpu = torch.cuda.get_device_name() if device.startswith("cuda") else "none"
    if args.target == "shield":
        print(f"shield task (stage 2, level 9); CPU: {cpu}; GPU: {gpu}; learner on {device}")
        print(f"{'envs':>6} {'fidelity':>10} {'backend':>10} {'env':>10} {'+inference':>12} {'+training':>12} {'peak GPU GB':>12}")
        for fidelity in args.fidelity:
            for n in args.num_envs:
                r = bench_shield(n, fidelity, args.backend, device, args.steps, args.train_iterations)
                print(f"{r['num_envs']:>6} {r['fidelity']:>10} {r['backend']:>10} {r['env']:>10,.0f} {r['inference']:>12,.0f} "
                      f"{r['training']:>12,.0f} {r['peak_gpu_gb']:>12.2f}", flush=True)
        print("figures are env-steps/s (one env-step = one 50 Hz policy step of one robot)")
        return
    print(f"loco task, policy step = 4 physics substeps of 5 ms; CPU: {cpu}; GPU: {gpu}; learner on {device}")
    print(f"{'envs':>6} {'backend':>8} {'threads':>8} {'physics':>12} {'+inference':>12} {'+training':>12} "
          f"{'train/infer':>12} {'peak GPU GB':>12}")
    for n in args.num_envs:
        r = bench_sim(n, args.backend, device, args.steps, args.threads, args.train_iterations)
        print(f"{r['num_envs']:>6} {r['backend']:>8} {r['threads']:>8} {r['physics']:>12,.0f} {r['inference']:>12,.0f} "
              f"{r['training']:>12,.0f} {r['training'] / r['inference']:>12.2f} {r['peak_gpu_gb']:>12.2f}", flush=True)
    print("figures are env-steps/s (one env-step = one 50 Hz policy step of one robot)")


if __name__ == "__main__":
    main()
