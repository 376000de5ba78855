"""reasan-bench pipeline: ms per 50 Hz tick of each deployed module and of the chains, ONNX Runtime on one
pinned CPU core. Runs where only numpy and onnxruntime are installed (the robot); torch is needed only to
make random-weight stand-ins for modules missing from the models folder."""

from __future__ import annotations

import datetime
import os
import platform
import tempfile
import time
from pathlib import Path

from reasan.errors import ReasanError
from reasan.interface import (
    COMMAND_DIM, LOCO_NUM_ACTIONS, LOCO_OBS_DIM, NAV_PROPRIO_LAYOUT, NUM_RAYS, SHIELD_PROPRIO_LAYOUT,
)


def _layout_size(layout) -> int:
    return sum(size for _, size, _ in layout)


PIPELINE_OBS_DIMS = {
    "loco": {"actor": LOCO_OBS_DIM, "critic": 88},
    "shield": {"proprio": _layout_size(SHIELD_PROPRIO_LAYOUT), "priv": 6, "rays": NUM_RAYS, "critic_rays": 3 * NUM_RAYS},
    "nav": {"proprio": _layout_size(NAV_PROPRIO_LAYOUT), "priv": 5, "rays": NUM_RAYS, "critic_rays": 3 * NUM_RAYS},
}
"""Observation sizes of random-weight stand-ins (the critic groups only shape the unused critic)."""
PIPELINE_NUM_ACTIONS = {"loco": LOCO_NUM_ACTIONS, "shield": COMMAND_DIM, "nav": COMMAND_DIM}


def random_policy_onnx(family: str, path: Path, env_cfg: dict | None = None, seed: int = 0) -> Path:
    """A random-weight actor of the release's size (default agent config) exported with full metadata;
    ``env_cfg`` names its lower modules (loco_model, shield_model)."""
    import torch

    from reasan import config
    from reasan.policies.export import export_onnx
    from reasan.deploy.metadata import ROBOT_METADATA
    from reasan.policies.runners import build_actor
    from reasan.policies.agent import AgentCfg, RayAgentCfg

    agent = AgentCfg() if family == "loco" else RayAgentCfg()
    infos = {"reasan": 1, "task": family, "family": family, "env_cfg": env_cfg or {}, "agent_cfg": config.to_dict(agent),
             "obs_dims": PIPELINE_OBS_DIMS[family], "num_actions": PIPELINE_NUM_ACTIONS[family]}
    torch.manual_seed(seed)
    actor = build_actor(infos, None)
    obs_dim = LOCO_OBS_DIM if family == "loco" else PIPELINE_OBS_DIMS[family]["proprio"] + NUM_RAYS
    metadata = {"task": family, "family": family, "iteration": 0, "obs_dim": obs_dim,
                "num_actions": infos["num_actions"], "rnn_hidden_dim": agent.model.rnn_hidden_dim,
                "random_weights": True, **ROBOT_METADATA[family](infos)}
    path.parent.mkdir(parents=True, exist_ok=True)
    export_onnx(actor, path, metadata)
    return path


def random_estimator_onnx(path: Path, variant: str = "lite") -> Path:
    """reasan.estimator's network (random weights) exported with its metadata as the one-tick graph (the one the
    pipeline runs, estimator_step.onnx)."""
    import torch

    from reasan.estimator.export import estimator_metadata, export_step_onnx
    from reasan.estimator.model import build_estimator

    torch.manual_seed(0)
    path.parent.mkdir(parents=True, exist_ok=True)
    metadata = {**estimator_metadata(variant, 0, None), "random_weights": True}
    export_step_onnx(build_estimator(variant), path, metadata)
    return path


def _pipeline_models(models_dir: Path, tmp: Path) -> tuple[dict[str, dict[str, Path]], dict[str, str]]:
    """Each policy's ONNX per precision and the estimator's: the ones in models_dir where the module exists, else
    random-weight ones in tmp (an int8 copy quantised from the float stand-in)."""
    from reasan.artifacts import ESTIMATOR_STEP_FILE, POLICY_FILE
    from reasan.deploy.estimator import estimator_onnx
    from reasan.deploy.pipeline import PRECISIONS, missing_model_message

    paths = {precision: {} for precision in PRECISIONS}
    sources = {}
    for module in ("loco", "shield", "nav"):
        folder = models_dir / module
        if (folder / POLICY_FILE).is_file():
            for precision, name in PRECISIONS.items():
                if not (folder / name).is_file():
                    raise ReasanError(missing_model_message(module, folder / name))
                paths[precision][module] = folder / name
            sources[module] = str(folder / PRECISIONS["int8"])
            continue
        from reasan.policies.quantize import add_int8

        lower = {f"{m}_model": str(paths["float"][m].parent) for m in ("loco", "shield") if m in paths["float"]}
        random_policy_onnx(module, tmp / module / POLICY_FILE, lower)
        add_int8(tmp / module)
        for precision, name in PRECISIONS.items():
            paths[precision][module] = tmp / module / name
        sources[module] = "random weights (temp)"
    shipped = estimator_onnx(models_dir / "estimator")
    if shipped.is_file():
        estimator, sources["estimator"] = shipped, str(shipped)
    else:
        estimator = random_estimator_onnx(tmp / "estimator" / ESTIMATOR_STEP_FILE)
        sources["estimator"] = "random weights (temp)"
    for precision in paths:
        paths[precision]["estimator"] = estimator
    return paths, sources


def cpu_model() -> str:
    """The CPU's model name (Linux /proc/cpuinfo), else the platform's processor or machine name."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def utc_now() -> str:
    """The time a benchmark ran, for its header and JSON (CPU speed varies between hours on shared hosts)."""
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")


class PinnedCore:
    """``with PinnedCore(cpu) as pin:`` runs the block on core ``cpu`` (default: the last allowed one) and
    restores the affinity after; the core is checked on construction (one-line error), before any work.
    ``pin.label`` names the core for a benchmark's header. Where the OS has no affinity call, nothing is pinned."""

    def __init__(self, cpu: int | None):
        self.allowed = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
        self.core = cpu if cpu is not None else (self.allowed[-1] if self.allowed else None)
        if self.core is not None and self.allowed and self.core not in self.allowed:
            raise ReasanError(f"--cpu {self.core} is not available to this process; allowed cores: {self.allowed}")
        self.label = f"core {self.core} of {len(self.allowed) or os.cpu_count()} ({cpu_model()})"

    def __enter__(self) -> "PinnedCore":
        if self.core is not None and self.allowed:
            os.sched_setaffinity(0, {self.core})
        return self

    def __exit__(self, *exc) -> None:
        if self.allowed:
            os.sched_setaffinity(0, set(self.allowed))


def bench_pipeline(models_dir: Path, ticks: int, warmup: int, cpu: int | None) -> dict:
    """ms per 50 Hz tick of each module and of four chains with the int8 policies (the pipeline's default), and of
    the full chain with the float ones; ONNX Runtime with one thread, pinned to one core."""
    import numpy as np
    import onnxruntime as ort

    from reasan.deploy.pipeline import Pipeline, Sensors

    pin = PinnedCore(cpu)
    rng = np.random.default_rng(0)
    sensors = [Sensors(gyro=rng.normal(0, 0.5, 3), gravity=np.array([0.0, 0.0, -1.0]) + rng.normal(0, 0.05, 3),
                       joint_pos=rng.normal(0, 0.3, 12), joint_vel=rng.normal(0, 2, 12), rays=rng.uniform(0, 1, 180),
                       lidar_grid=rng.uniform(0, 3, (30, 180)), goal=rng.normal(0, 4, 2), command=rng.uniform(-1, 1, 3))
               for _ in range(16)]
    full = ("loco", "shield", "nav", "estimator")
    with tempfile.TemporaryDirectory() as tmp:
        paths, sources = _pipeline_models(Path(models_dir), Path(tmp))
        int8, fp32 = paths["int8"], paths["float"]
        chains = {
            "loco": {m: int8[m] for m in ("loco",)},
            "shield+loco (GT rays)": {m: int8[m] for m in ("loco", "shield")},
            "nav+shield+loco (GT rays)": {m: int8[m] for m in ("loco", "shield", "nav")},
            "estimator+nav+shield+loco": {m: int8[m] for m in full},
            "estimator+nav+shield+loco, float policies": {m: fp32[m] for m in full},
        }
        with pin:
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
                module_ms.setdefault(name, per_module)
    stats = lambda xs: {"median_ms": float(np.median(xs)), "p99_ms": float(np.percentile(xs, 99))}  # noqa: E731
    return {
        "date": utc_now(), "cpu": pin.label, "onnxruntime": ort.__version__, "intra_op_threads": 1, "ticks": ticks,
        "warmup": warmup,
        "modules": {m: {"model": sources[m], **stats(module_ms["estimator+nav+shield+loco"][m])}
                    for m in ("estimator", "nav", "shield", "loco")},
        "float_modules": {m: stats(module_ms["estimator+nav+shield+loco, float policies"][m])
                          for m in ("nav", "shield", "loco")},
        "chains": {name: stats(xs) for name, xs in results.items()},
    }


def print_pipeline(r: dict) -> None:
    print(f"pipeline latency per 50 Hz tick, {r['date']}: ONNX Runtime {r['onnxruntime']}, 1 intra-op thread, pinned to "
          f"{r['cpu']}; {r['ticks']} ticks after {r['warmup']} warm-up")
    print(f"{'module / chain':<32} {'median ms':>10} {'p99 ms':>8}  model")
    for m, s in r["modules"].items():
        print(f"{m:<32} {s['median_ms']:>10.3f} {s['p99_ms']:>8.3f}  {s['model']}")
    for m, s in r["float_modules"].items():
        print(f"{m + ', float':<32} {s['median_ms']:>10.3f} {s['p99_ms']:>8.3f}")
    for name, s in r["chains"].items():
        print(f"{'chain ' + name:<32} {s['median_ms']:>10.3f} {s['p99_ms']:>8.3f}")
    print("module rows: the module's inference inside the full chain (int8 policies, the pipeline's default; ', float': "
          "in the float chain); chain rows: a whole tick (observation building, checks and every module)")
