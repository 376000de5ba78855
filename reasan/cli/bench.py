"""reasan-bench sim|shield|raycast|update|pipeline|estimator: env-steps/s of the loco task (physics only, + policy
inference, + PPO training) and of the shield task in both fidelities; ray-casting ms per call; a profile of one loco
PPO iteration (phases, host syncs, operators); deployed-pipeline latency per 50 Hz tick and module on one CPU core;
exported estimators' validation loss, ray error and latency side by side."""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from reasan.cli import user_errors
from reasan.cli.outputs import add_version, check_output, check_positive, write_json
from reasan.errors import ReasanError

TARGETS = ("sim", "shield", "raycast", "update", "pipeline", "estimator")


@user_errors
def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="reasan-bench", description=__doc__)
    p.add_argument("target", help=f"one of: {', '.join(TARGETS)}")
    p.add_argument("--backend", default=None, help="sim backend (default: the fastest available)")
    p.add_argument("--device", default=None, help="learner device (default: cuda if available, else cpu)")
    p.add_argument("--num-envs", type=int, nargs="+", default=[16, 64, 256])
    p.add_argument("--steps", type=int, default=50, help="policy steps per measurement")
    p.add_argument("--threads", type=int, default=0, help="cpu backend threads (0 = all cores)")
    p.add_argument("--train-iterations", type=int, default=2, help="sim, shield: timed PPO iterations; update: "
                   "profiled iterations")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="update: agent settings to profile, e.g. agent.ppo.use_mixed_precision=true")
    p.add_argument("--fidelity", nargs="+", default=["kinematic", "physics"], help="shield: fidelities to measure")
    p.add_argument("--num-worlds", type=int, nargs="+", default=None, help="raycast: worlds per call "
                                                                           "(default 4096 on cuda, 256 on cpu)")
    p.add_argument("--scene", default="obstacles", choices=("obstacles", "maze"), help="raycast: 40 random obstacles "
                   "per world, or 40 x 40 mazes (~780 wall boxes): primitive loop vs culled kernels vs BVH")
    p.add_argument("--models-dir", type=Path, default=Path("models"), help="pipeline: folder of exported modules "
                   "(missing ones are replaced by random-weight models)")
    p.add_argument("--ticks", type=int, default=500, help="pipeline: timed ticks per chain")
    p.add_argument("--warmup", type=int, default=50, help="pipeline: untimed ticks first")
    p.add_argument("--cpu", type=int, default=None, help="pipeline, estimator: core to pin to (default: the last "
                   "allowed one)")
    p.add_argument("--out", type=Path, default=None, help="pipeline, estimator: also write the figures to this JSON file")
    p.add_argument("--models", type=Path, nargs="+", default=None, help="estimator: exported estimator folders or "
                   ".onnx files to compare (the first is the reference; default models/estimator)")
    p.add_argument("--data", type=Path, default=None, help="estimator: a collection (its val/ split is used) or a shard "
                   "folder, from reasan-train estimator --collect")
    p.add_argument("--frames", type=int, default=None, help="estimator: evaluate this many evenly spaced frames "
                   "(default all)")
    add_version(p)
    args = p.parse_args(argv)
    if args.target not in TARGETS:
        raise ReasanError(f"unknown benchmark {args.target!r}; valid: {', '.join(TARGETS)}")
    check_output(args.out, ".json", "--out")
    check_positive(steps=args.steps, train_iterations=args.train_iterations)
    for flag, counts in (("--num-envs", args.num_envs), ("--num-worlds", args.num_worlds or [])):
        if any(n < 1 for n in counts):
            raise ReasanError(f"{flag} counts must be at least 1, got {counts}")
    if args.target == "estimator":
        from reasan.cli.bench_estimator import bench_estimator, print_estimator

        if args.data is None:
            raise ReasanError("reasan-bench estimator needs --data: a collection from reasan-train estimator --collect")
        check_positive(frames=args.frames)
        r = bench_estimator(args.models or [Path("models/estimator")], args.data, args.frames, args.cpu)
        print_estimator(r)
        if args.out is not None:
            write_json(args.out, r)
            print(f"wrote {args.out}")
        return
    if args.target == "pipeline":  # numpy and onnxruntime only: this also runs on the robot
        from reasan.cli.bench_pipeline import bench_pipeline, print_pipeline

        if args.ticks < 1 or args.warmup < 0:
            raise ReasanError("--ticks must be at least 1 and --warmup at least 0")
        r = bench_pipeline(args.models_dir, args.ticks, args.warmup, args.cpu)
        print_pipeline(r)
        if args.out is not None:
            write_json(args.out, r)
            print(f"wrote {args.out}")
        return
    import torch

    from reasan.cli.bench_sim import bench_raycast, bench_shield, bench_sim
    from reasan.devices import torch_device
    from reasan.sim.batched import BACKENDS

    if args.backend is not None and args.backend not in BACKENDS:
        raise ReasanError(f"unknown --backend {args.backend!r}; valid backends: {', '.join(BACKENDS)}")

    device = str(torch_device(args.device or ("cuda" if torch.cuda.is_available() else "cpu")))
    if args.target == "raycast" and args.scene == "maze":
        return print_raycast_maze(args.num_worlds or [4096 if device.startswith("cuda") else 256], device)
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
    from reasan.cli.bench_pipeline import cpu_model, utc_now

    cpu = f"{os.cpu_count()} cores ({cpu_model()}), {utc_now()}"
    gpu = torch.cuda.get_device_name() if device.startswith("cuda") else "none"
    if args.target == "update":
        from reasan.cli.bench_update import bench_update, print_update

        print(f"CPU: {cpu}")
        results = [bench_update(n, args.backend, device, args.threads, args.train_iterations, args.overrides)
                   for n in args.num_envs]
        for r in results:
            print_update(r)
        if args.out is not None:
            write_json(args.out, {"date": utc_now(), "cpu": cpu, "runs": results})
            print(f"wrote {args.out}")
        return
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


def print_raycast_maze(worlds: list[int], device: str) -> None:
    import torch

    from reasan.cli.bench_sim import bench_raycast_maze

    where = torch.cuda.get_device_name() if device.startswith("cuda") else f"{os.cpu_count()} cores"
    print(f"ray casting in 40 x 40 mazes on {device} ({where}); ms per call (loop: every slot; culled: the slots "
          f"within 3.6 m, their selection included, as the evaluation casts; bvh: reasan.raycast.bvh)")
    print(f"{'worlds':>7} {'boxes':>6} {'build s':>8} {'fan loop':>9} {'culled':>7} {'bvh':>7}"
          f" {'lidar loop':>11} {'culled':>7} {'bvh':>7}")
    keys = ("fan_loop_ms", "fan_culled_ms", "fan_bvh_ms", "lidar_loop_ms", "lidar_culled_ms", "lidar_bvh_ms")
    for n in worlds:
        r = bench_raycast_maze(n, device)
        if not all(math.isfinite(r[k]) and r[k] > 0.0 for k in keys):
            raise ReasanError(f"maze raycast benchmark on {device} with {n} worlds gave no valid timing")
        print(f"{n:>7} {r['boxes_per_world']:>6.0f} {r['bvh_build_s']:>8.2f} {r['fan_loop_ms']:>9.1f} "
              f"{r['fan_culled_ms']:>7.1f} {r['fan_bvh_ms']:>7.1f} {r['lidar_loop_ms']:>11.1f} "
              f"{r['lidar_culled_ms']:>7.1f} {r['lidar_bvh_ms']:>7.1f}", flush=True)


if __name__ == "__main__":
    main()
