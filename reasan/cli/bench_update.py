"""reasan-bench update: where one PPO iteration of the loco task spends its time (collection, returns, update),
its host syncs and its costliest operators, read with torch.profiler. The update's host syncs stall the GPU's
queue, so their count is printed beside the time."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import torch

PHASES = ("reasan.collect", "reasan.returns", "reasan.update")
"""torch.profiler.record_function labels of reasan.train.runner.Trainer.train."""
COLLECT_PARTS = ("reasan.collect.act", "reasan.collect.env_step", "reasan.collect.store", "reasan.env.physics",
                 "reasan.env.resets", "reasan.env.events", "reasan.env.observations")
"""Sub-ranges of the collection (Trainer.train, BatchedEnv.step): where its host time goes."""
SYNC_EVENTS = ("cudaStreamSynchronize", "cudaDeviceSynchronize", "cudaEventSynchronize")
SCALAR_READS = ("aten::item", "aten::_local_scalar_dense")


def _sync() -> None:
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        torch.cuda.synchronize()


def _sync_sites(trainer, top: int = 8) -> list[dict]:
    """The lines of reasan or rsl-rl that synchronise host and device most often over one more iteration, read from
    CUDA's sync debug mode (a warning at every synchronising operation; the innermost frame outside torch names it)."""
    import collections
    import traceback
    import warnings

    sites: collections.Counter = collections.Counter()

    def record(message, category, filename, lineno, file=None, line=None):
        if "synchroniz" not in str(message):
            return
        frames = [f for f in traceback.extract_stack()[:-1] if "/torch/" not in f.filename and "/warnings" not in f.filename]
        if frames:
            sites[f"{Path(frames[-1].filename).parent.name}/{Path(frames[-1].filename).name}:{frames[-1].lineno}"] += 1

    torch.cuda.set_sync_debug_mode("warn")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            warnings.showwarning = record
            trainer.train(1, verbose=False)
            _sync()
    finally:
        torch.cuda.set_sync_debug_mode("default")
    return [{"site": site, "syncs": n} for site, n in sites.most_common(top)]


def bench_update(num_envs: int, backend: str | None, device: str, threads: int, iterations: int,
                 overrides: list[str] | None = None, top: int = 12) -> dict:
    """Time ``iterations`` loco PPO iterations after one warm-up, then profile as many; overrides are ``agent.``
    --set items."""
    from torch.autograd import DeviceType
    from torch.profiler import ProfilerActivity, profile

    from reasan import config
    from reasan.cli.train import TrainCfg
    from reasan.tasks.loco import LocoEnv
    from reasan.tasks.loco_cfg import LocoEnvCfg
    from reasan.tasks.registry import get_task
    from reasan.train.runner import Trainer

    task = get_task("loco")
    cfg = TrainCfg(env=LocoEnvCfg(num_envs=num_envs, backend=backend, num_threads=threads), agent=task.agent_cfg())
    config.apply_overrides(cfg, overrides or [])
    env = LocoEnv(cfg.env)
    cuda = device.startswith("cuda")
    activities = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if cuda else [])
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(task, cfg.env, cfg.agent, env, Path(tmp), device=device)
        trainer.train(1, verbose=False)  # warm-up: allocation, cuDNN plans, warp kernels
        _sync()
        start = time.perf_counter()  # the speed without the profiler, which adds host time to every operator
        trainer.train(iterations, verbose=False)
        _sync()
        plain_s = time.perf_counter() - start
        start = time.perf_counter()
        with profile(activities=activities) as prof:
            trainer.train(iterations, verbose=False)
            _sync()
        wall_s = time.perf_counter() - start
        sync_sites = _sync_sites(trainer) if cuda else []
    events = prof.key_averages()
    # a record_function range on CUDA appears twice, host-side and as a device annotation (no host time)
    by_name = {e.key: e for e in events if e.device_type == DeviceType.CPU}
    on_device = {e.key: e for e in events if e.device_type != DeviceType.CPU}

    def total_ms(name: str) -> float:
        e = by_name.get(name)
        return 0.0 if e is None else e.cpu_time_total / 1e3 / iterations

    def device_ms(name: str) -> float:
        e = on_device.get(name)
        return 0.0 if e is None else e.device_time_total / 1e3 / iterations

    def count(names) -> float:
        return sum(by_name[n].count for n in names if n in by_name) / iterations

    self_key = "self_device_time_total" if cuda else "self_cpu_time_total"
    ranked = sorted((e for e in events if not e.key.startswith("reasan.")), key=lambda e: getattr(e, self_key),
                    reverse=True)[:top]
    steps = cfg.agent.num_steps_per_env * num_envs
    return {
        "num_envs": num_envs, "backend": env.sim.backend, "device": device,
        "gpu": torch.cuda.get_device_name() if cuda else "none",
        "ppo": {"epochs": cfg.agent.ppo.num_learning_epochs, "mini_batches": cfg.agent.ppo.num_mini_batches,
                "steps_per_env": cfg.agent.num_steps_per_env, "tf32": cfg.agent.tf32,
                "mixed_precision": cfg.agent.ppo.use_mixed_precision},
        "iteration_ms": plain_s * 1e3 / iterations, "env_steps_per_s": steps * iterations / plain_s,
        "profiled_iteration_ms": wall_s * 1e3 / iterations,
        "sync_free_batches": cfg.agent.sync_free_batches, "fused_adam": cfg.agent.fused_adam,
        "sync_free_update": cfg.agent.sync_free_update,
        "phases_ms": {name.split(".")[1]: total_ms(name) for name in PHASES},
        "phases_device_ms": {name.split(".")[1]: device_ms(name) for name in PHASES} if cuda else {},
        "collect_parts_ms": {name.split(".", 1)[1]: total_ms(name) for name in COLLECT_PARTS},
        "host_syncs": count(SYNC_EVENTS), "scalar_reads": count(SCALAR_READS),
        "sync_sites": sync_sites,
        "top_ops": [{"name": e.key, "self_ms": getattr(e, self_key) / 1e3 / iterations, "calls": e.count / iterations}
                    for e in ranked],
    }


def print_update(r: dict) -> None:
    p = r["ppo"]
    print(f"loco PPO iteration, {r['num_envs']} envs on {r['backend']} physics, learner on {r['device']} ({r['gpu']}); "
          f"{p['epochs']} epochs x {p['mini_batches']} mini-batches of {p['steps_per_env']} steps, tf32 {p['tf32']}, "
          f"bf16 {p['mixed_precision']}, mini-batches laid out once per update {r['sync_free_batches']}, "
          f"fused Adam {r['fused_adam']}, sync-free update {r['sync_free_update']}")
    print(f"iteration {r['iteration_ms']:.1f} ms = {r['env_steps_per_s']:,.0f} env-steps/s with the update")
    print(f"under the profiler: iteration {r['profiled_iteration_ms']:.1f} ms; "
          + ", ".join(f"{k} {v:.1f} ms" for k, v in r["phases_ms"].items()))
    print("of the collection (host time): " + ", ".join(f"{k} {v:.1f} ms" for k, v in r["collect_parts_ms"].items()))
    if r["phases_device_ms"]:
        print("device time in those phases: " + ", ".join(f"{k} {v:.1f} ms" for k, v in r["phases_device_ms"].items()))
    print(f"per iteration: {r['host_syncs']:.0f} host syncs (stream/device/event synchronize), "
          f"{r['scalar_reads']:.0f} scalar reads (.item())")
    if r["sync_sites"]:
        print("most frequent synchronising lines (one iteration, CUDA sync debug mode): "
              + ", ".join(f"{s['site']} x{s['syncs']}" for s in r["sync_sites"]))
    print(f"{'operator':<48} {'self ms':>9} {'calls':>7}")
    for op in r["top_ops"]:
        print(f"{op['name'][:48]:<48} {op['self_ms']:>9.2f} {op['calls']:>7.0f}")
