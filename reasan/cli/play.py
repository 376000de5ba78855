"""reasan-play <scenario>: run shipped (or your) models in CPU MuJoCo and print what they did."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from reasan.cli import user_errors
from reasan.robots.go2 import go2
from reasan.errors import ReasanError
from reasan.paths import MODELS_DIR

SCENARIOS = ("walk", "herding", "softchase", "shield-bench")
"""Scenarios available now; the navigation scenarios arrive with the nav module."""
SHIELD_SCENARIOS = {"herding": ("herding",), "softchase": ("softchase",),
                    "shield-bench": ("herding", "softchase", "free_space")}
"""Shield scenarios: the benchmark parts each runs (reasan.eval.shield_eval), for the shield and pass-through."""


def default_loco_model() -> Path:
    path = MODELS_DIR / "loco" / "policy.onnx"
    if not path.is_file():
        raise ReasanError(f"no shipped loco model at {path}; pass --policy or train one with reasan-train loco "
                          f"and export it with reasan-export RUN --out models/loco")
    return path


def print_tour(results, falls: int) -> None:
    print(f"{'segment':<16}{'command (vx vy wz)':>22}{'measured (vx vy wz)':>24}{'lin err':>10}{'yaw err':>10}")
    for r in results:
        cmd = " ".join(f"{v:+.2f}" for v in r.command)
        vel = " ".join(f"{v:+.2f}" for v in r.mean_velocity)
        print(f"{r.name:<16}{cmd:>22}{vel:>24}{r.lin_error_m_s:>10.3f}{r.yaw_error_rad_s:>10.3f}")
    print(f"falls: {falls}")


def print_benchmark(summary: dict) -> None:
    print(f"{'command family':<18}{'segments':>9}{'lin err m/s':>13}{'yaw err rad/s':>15}{'bar':>6}")
    for name, row in summary["families"].items():
        print(f"{name:<18}{row['segments']:>9}{row['lin_error_m_s']:>13.3f}{row['yaw_error_rad_s']:>15.3f}"
              f"{'ok' if row['pass'] else 'MISS':>6}")
    print(f"falls: {summary['falls_percent']:.1f} % of {summary['episodes']} episodes of {summary['episode_s']:g} s "
          f"(randomised dynamics, pushes and sensor noise on)")


def render_scene_png(name: str, path: Path, seed: int) -> None:
    import imageio.v2 as imageio

    from reasan.eval.scenes import render

    imageio.imwrite(path, render(name, seed))
    print(f"{name} (seed {seed}): {path}")


def run_shield_scenarios(args) -> dict:
    from reasan.eval import shield_eval

    if args.episodes < 1 or args.seeds < 1:
        raise ReasanError(f"--episodes and --seeds must be at least 1 (got {args.episodes} and {args.seeds})")
    loco = args.loco or MODELS_DIR / "loco"
    shield_eval.check_loco(loco)
    shield = shield_eval.load_shield(args.shield or MODELS_DIR / "shield", batch=args.episodes)
    bench = shield_eval.ShieldBenchCfg(episodes=args.episodes, seeds=tuple(range(args.seed, args.seed + args.seeds)),
                                       loco_model=str(loco))
    policies = {shield_eval.REA: shield, shield_eval.PASS_THROUGH: shield_eval.PassThrough(args.episodes)}
    recorder = None
    if args.video is not None:
        from reasan.eval.video import VideoRecorder

        recorder = VideoRecorder(args.video, policy_hz=1.0 / go2.POLICY_DT_S)
    try:
        results = shield_eval.run_benchmark(policies, bench, SHIELD_SCENARIOS[args.scenario],
                                            progress=lambda what: print(f"running {what}", flush=True),
                                            frame_callback=recorder and recorder.capture)
    finally:
        if recorder is not None:
            recorder.close()
    results["config"]["shield"] = str(args.shield or MODELS_DIR / "shield")
    print(shield_eval.format_results(results))
    if recorder is not None:
        print(f"video (world 0, {shield_eval.REA}, first seed): {args.video}")
    return results


@user_errors
def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="reasan-play", description=__doc__)
    p.add_argument("scenario", nargs="?", default=None, help=f"one of: {', '.join(SCENARIOS)}")
    p.add_argument("--scene", default=None, help="draw a scene top-down instead of playing: softchase, scatter, "
                                                 "maze, scasparse, scadense, dymaze, hold (with --render FILE.png)")
    p.add_argument("--render", type=Path, default=None, help="--scene: the PNG to write")
    p.add_argument("--policy", type=Path, default=None, help="loco model: .onnx, checkpoint or run folder "
                                                              "(default models/loco/policy.onnx)")
    p.add_argument("--eval", action="store_true", help="walk: the randomised tracking benchmark instead of the tour")
    p.add_argument("--episodes", type=int, default=100, help="--eval: number of 20 s episodes; shield scenarios: "
                                                               "trials per seed (parallel worlds)")
    p.add_argument("--seed", type=int, default=0, help="(first) seed")
    p.add_argument("--seeds", type=int, default=1, help="shield scenarios: number of seeds (seed, seed+1, ...); "
                                                        "rates are mean ± std over them")
    p.add_argument("--shield", type=Path, default=None, help="shield scenarios: shield model (.onnx, checkpoint, run "
                                                              "folder or exported folder; default models/shield)")
    p.add_argument("--loco", type=Path, default=None, help="shield scenarios: the frozen loco model under the shield "
                                                            "(default models/loco)")
    p.add_argument("--video", type=Path, default=None, help="write an mp4 of the run (walk tour; shield scenarios: "
                                                             "world 0 of the shield's first seed, each part)")
    p.add_argument("--out", type=Path, default=None, help="write the results as JSON")
    args = p.parse_args(argv)
    if args.scene is not None:
        return render_scene_png(args.scene, args.render or Path(f"{args.scene}.png"), args.seed)
    if args.scenario is None:
        raise ReasanError(f"no scenario given; valid scenarios: {', '.join(SCENARIOS)} (or --scene NAME --render FILE.png)")
    if args.scenario not in SCENARIOS:
        raise ReasanError(f"unknown scenario {args.scenario!r}; valid scenarios: {', '.join(SCENARIOS)}")
    if args.scenario in SHIELD_SCENARIOS:
        summary = run_shield_scenarios(args)
        if args.out is not None:
            args.out.write_text(json.dumps(summary, indent=2) + "\n")
        return None
    from reasan.deploy.policy import load_policy
    from reasan.eval import walk

    path = args.policy or default_loco_model()
    if args.eval:
        policy = load_policy(path, batch=args.episodes)
        summary = walk.run_benchmark(policy, episodes=args.episodes, seed=args.seed)
        print_benchmark(summary)
    else:
        policy = load_policy(path, batch=1)
        recorder = None
        if args.video is not None:
            from reasan.eval.video import VideoRecorder

            recorder = VideoRecorder(args.video, policy_hz=1.0 / go2.POLICY_DT_S)
        try:
            results, falls = walk.run_tour(policy, seed=args.seed, frame_callback=recorder and recorder.capture)
        finally:
            if recorder is not None:
                recorder.close()
        print_tour(results, falls)
        summary = {"segments": [vars(r) for r in results], "falls": falls}
        if recorder is not None:
            print(f"video: {args.video}")
    if args.out is not None:
        args.out.write_text(json.dumps(summary, indent=2) + "\n")


if __name__ == "__main__":
    main()
