"""reasan-play <scenario>: run shipped (or your) models in CPU MuJoCo and print what they did.

Scenarios: walk (loco tour / --eval benchmark), herding, softchase, shield-bench (the shield benchmark), the
navigation scenarios scasparse, scadense, maze, dymaze, hold, multirobot, mesh (the shipped office, or your own
mesh with --mesh-scene FILE.toml; reasan.eval.scenarios) and paper (Tables I and II into paper-results.md
in the working folder, or --results-md; reasan.eval.paper)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from reasan.cli import user_errors
from reasan.cli.outputs import add_version, check_output, check_positive, model_record, write_json
from reasan.robots.go2 import go2
from reasan.errors import ReasanError
from reasan.paths import MODELS_DIR
from reasan.progress import set_quiet

NAV_SCENARIOS = ("scasparse", "scadense", "maze", "dymaze", "hold", "multirobot", "mesh")
SCENARIOS = ("walk", "herding", "softchase", "shield-bench", *NAV_SCENARIOS, "paper")
NAV_EPISODES, PAPER_EPISODES, PAPER_SEEDS = 10, 5, 2
"""Default --episodes of the navigation scenarios and of paper (with its default --seeds)."""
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


def _against(value: float, bar: float | None) -> str:
    """A figure with the bar it is held to: "0.412 (bar <= 0.20)", or the figure alone where the family has none."""
    return f"{value:.3f}" if bar is None else f"{value:.3f} (bar <= {bar:.2f})"


def print_benchmark(summary: dict) -> None:
    print(f"{'command family':<18}{'segments':>9}{'lin err m/s':>22}{'yaw err rad/s':>22}{'verdict':>9}")
    for name, row in summary["families"].items():
        bar_lin, bar_yaw = row["bar_lin_m_s"], row["bar_yaw_rad_s"]
        print(f"{name:<18}{row['segments']:>9}{_against(row['lin_error_m_s'], bar_lin):>22}"
              f"{_against(row['yaw_error_rad_s'], bar_yaw):>22}{'ok' if row['pass'] else 'MISS':>9}")
    ground = "" if summary["terrain"] == "flat" else f", {summary['terrain']} terrain"
    verdict = "ok" if summary["falls_pass"] else "MISS"
    print(f"falls: {summary['falls_percent']:.1f} % (bar < {summary['max_falls_percent']:g} %) of {summary['episodes']} "
          f"episodes of {summary['episode_s']:g} s (randomised dynamics, pushes and sensor noise on{ground})  {verdict}")
    print(f"benchmark: {'pass' if summary['pass'] else 'fail'} (pass = every row ok; the bars and where the shipped "
          f"models stand: README, Shipped models)")


def check_terrain_flag(terrain: str | None) -> str:
    """--terrain: a terrain kind (default flat)."""
    from reasan.scene.terrain import TERRAIN_KINDS

    if terrain is not None and terrain not in TERRAIN_KINDS:
        raise ReasanError(f"unknown --terrain {terrain!r}; valid: {', '.join(TERRAIN_KINDS)}")
    return terrain or "flat"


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
    policies = shield_eval.make_rows((args.modules or "rea,pass-through").split(","), args.episodes,
                                     args.shield or MODELS_DIR / "shield", loco)
    args.loco, args.shield = loco, args.shield or MODELS_DIR / "shield"  # recorded in --out
    if args.video is not None and args.fidelity != "physics":
        raise ReasanError("--video renders CPU MuJoCo; drop it or use --fidelity physics")
    bench = shield_eval.ShieldBenchCfg(episodes=args.episodes, seeds=tuple(range(args.seed, args.seed + args.seeds)),
                                       loco_model=str(loco), fidelity=args.fidelity)
    shield_eval.check_bench(bench)
    recorder = None
    if args.video is not None:
        from reasan.eval import captions
        from reasan.eval.video import VideoRecorder

        recorder = VideoRecorder(args.video, policy_hz=1.0 / go2.POLICY_DT_S, caption=captions.shield)
    try:
        results = shield_eval.run_benchmark(policies, bench, SHIELD_SCENARIOS[args.scenario],
                                            progress=_progress,
                                            frame_callback=recorder and recorder.capture)
    finally:
        if recorder is not None:
            recorder.close()
    results["config"]["shield"] = str(args.shield or MODELS_DIR / "shield")
    print(shield_eval.format_results(results))
    if recorder is not None:
        print(f"video (world 0, {next(iter(policies))}, first seed): {args.video}")
    return results


def _progress(what: str) -> None:
    from reasan.progress import write

    write(f"running {what}" if "\n" not in what else what)


def _model_paths(args) -> dict:
    return {"loco": args.loco or args.policy, "shield": args.shield, "nav": args.nav, "estimator": args.estimator}


def run_nav_scenario(args) -> dict:
    from reasan.eval import report, scenarios, systems as scenario_systems

    episodes = NAV_EPISODES if args.episodes is None else args.episodes
    cfg = scenario_systems.ScenarioCfg(scenario=args.scenario, episodes=episodes,
                                seeds=tuple(range(args.seed, args.seed + args.seeds)), rays=args.rays,
                                episode_s=args.episode_s, robots=args.robots, onnx=args.onnx,
                                mesh_scene=args.mesh_scene and str(args.mesh_scene), static_rays=args.static_rays)
    scenario_systems.check_cfg(cfg)
    systems = scenario_systems.make_systems((args.modules or "reasan").split(","), args.models_dir, rays=args.rays,
                                            **_model_paths(args))
    scenario_systems.check_systems(cfg, systems)
    if cfg.scenario == "mesh":  # read and check the mesh and its routes before any work
        from reasan.eval.scene_batch import mesh_routes

        mesh_routes(cfg, 1)
    recorder = None
    if args.video is not None:
        from reasan.eval import captions
        from reasan.eval.video import VideoRecorder

        recorder = VideoRecorder(args.video, policy_hz=1.0 / go2.POLICY_DT_S, caption=captions.scenario)
    try:
        result = scenarios.run_scenario(cfg, systems, progress=_progress, frame_callback=recorder and recorder.capture)
    finally:
        if recorder is not None:
            recorder.close()
    print(report.format_results(result))
    if recorder is not None:
        print(f"video (world 0, {systems[0].label}, seed {args.seed}): {args.video}")
    if args.plot is not None:
        from reasan.eval import plots

        label = next((s.label for s in systems if s.shield is not None), systems[0].label)
        trace = result["traces"][label]
        plots.write_png(args.plot, plots.episode_figure(trace))
        print(f"plot (world 0, {label}, seed {args.seed}: {trace.outcome}): {args.plot}")
    return report.jsonable(result)


def run_paper(args, argv) -> dict:
    from reasan.eval import paper

    episodes = PAPER_EPISODES if args.episodes is None else args.episodes
    seeds = args.seeds if args.seeds_given else PAPER_SEEDS
    out = paper.run_paper(args.models_dir or MODELS_DIR, episodes, tuple(range(args.seed, args.seed + seeds)),
                          episode_s=args.episode_s, onnx=args.onnx, progress=_progress, **_model_paths(args))
    print(paper.format_paper(out))
    command = "reasan-play " + " ".join(argv if argv is not None else sys.argv[1:])
    existed = args.results_md.exists()
    path = paper.write_results_md(out, args.results_md, command)
    print(f"results: {path}{' (replaced the earlier one)' if existed else ''}")
    return out


@user_errors
def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="reasan-play", description=__doc__)
    p.add_argument("scenario", nargs="?", default=None, help=f"one of: {', '.join(SCENARIOS)}")
    p.add_argument("--scene", default=None, help="draw a scene top-down instead of playing: softchase, scatter, "
                                                 "maze, scasparse, scadense, dymaze, hold, office (with --render "
                                                 "FILE.png)")
    p.add_argument("--mesh-scene", type=Path, default=None, help="mesh: your scene file (TOML naming a .obj / .stl / "
                                                                  ".glb and its routes; docs/scenarios.md, Mesh scenes; "
                                                                  "default the shipped office)")
    p.add_argument("--static-rays", default="auto", choices=("auto", "bvh", "primitives"),
                   help="navigation scenarios: cast static geometry (a mesh scene's, the layouts' static boxes) "
                        "through a BVH, the primitive kernels, or auto (BVH for mesh scenes, primitives for layouts, "
                        "the faster on the CPU); the rays agree within 1e-4 m")
    p.add_argument("--render", type=Path, default=None, help="--scene: the PNG to write")
    p.add_argument("--policy", type=Path, default=None, help="loco model: .onnx, checkpoint or run folder "
                                                              "(default models/loco/policy.onnx)")
    p.add_argument("--eval", action="store_true", help="walk: the randomised tracking benchmark instead of the tour")
    p.add_argument("--terrain", default=None, help="walk: the ground, flat (default), rough (1-3 cm noise), slopes or "
                                                   "steps (reasan.scene.terrain; robots spread over its rows)")
    p.add_argument("--episodes", type=int, default=None, help="--eval: number of 20 s episodes (default 100); shield "
                                                                "and navigation scenarios: episodes per seed, parallel "
                                                                f"worlds (default 100 / {NAV_EPISODES}; paper "
                                                                f"{PAPER_EPISODES})")
    p.add_argument("--seed", type=int, default=0, help="(first) seed")
    p.add_argument("--seeds", type=int, default=None, help="shield and navigation scenarios: number of seeds (seed, "
                                                           "seed+1, ...; default 1, paper "
                                                           f"{PAPER_SEEDS}); rates are mean ± std over them")
    p.add_argument("--shield", type=Path, default=None, help="shield scenarios: shield model (.onnx, checkpoint, run "
                                                              "folder or exported folder; default models/shield)")
    p.add_argument("--loco", type=Path, default=None, help="shield scenarios: the frozen loco model under the shield "
                                                            "(default models/loco)")
    p.add_argument("--fidelity", default="physics", choices=("physics", "kinematic"),
                   help="shield scenarios: CPU MuJoCo with the frozen loco (default) or the kinematic training "
                        "fidelity (the loco's fitted response)")
    p.add_argument("--nav", type=Path, default=None, help="REASAN: nav model (default models/nav)")
    p.add_argument("--estimator", type=Path, default=None, help="--rays estimator: estimator (.onnx, estimator.pt, a "
                                                                 "checkpoint or folder; default models/estimator)")
    p.add_argument("--models-dir", type=Path, default=None, help="navigation scenarios, paper: where loco/, shield/, "
                                                                  "nav/, estimator/ live (default models)")
    p.add_argument("--modules", default=None, help="navigation scenarios: comma-separated systems: reasan "
                                                    "(nav+shield+loco, the default), rea (shield with the goal "
                                                    "direction as command), cbf (the barrier filter over the rays, no "
                                                    "learning, instead of the shield), predictive (the predictive "
                                                    "filter over the rays, likewise), expert (the map expert on "
                                                    "ground-truth guidance instead of the nav policy), expert-cbf, "
                                                    "expert-predictive (the map expert through either filter), "
                                                    "expert-direct (the map expert straight to loco, no shield), "
                                                    "pass-through (goal direction to loco), end2end; shield benchmarks: "
                                                    "rows rea, pass-through (the default pair), cbf, ray-predictive (no "
                                                    "learning), expert, predictive (both privileged)")
    p.add_argument("--rays", default="gt", choices=("gt", "estimator"), help="navigation scenarios: ground-truth "
                                                                             "rays or the estimator on Mid-360 grids")
    p.add_argument("--onnx", action="store_true", help="navigation scenarios: one ONNX pipeline per world instead of "
                                                       "batched torch policies")
    p.add_argument("--episode-s", type=float, default=None, help="navigation scenarios: episode time (default 15 s "
                                                                   "Sca*/hold, 30 s maze/dymaze/multirobot, 40 s mesh)")
    p.add_argument("--robots", type=int, default=2, help="multirobot: robots per episode")
    p.add_argument("--plot", type=Path, default=None, help="navigation scenarios: PNG of world 0 (top-down with rays "
                                                            "and commands, commands before/after the shield over time)")
    p.add_argument("--results-md", type=Path, default=None, help="paper: the markdown to write (default "
                                                                  "paper-results.md here; the repository's table is "
                                                                  "docs/results.md)")
    p.add_argument("--video", type=Path, default=None, help="write an mp4 of the run (walk tour; shield scenarios: "
                                                             "world 0 of the shield's first seed, each part; navigation "
                                                             "scenarios: world 0 of the first system's first seed)")
    p.add_argument("--out", type=Path, default=None, help="write the results as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr (it is drawn only on a terminal)")
    add_version(p)
    args = p.parse_args(argv)
    set_quiet(args.quiet)
    args.seeds_given = args.seeds is not None
    args.seeds = 1 if args.seeds is None else args.seeds
    check_positive(episodes=args.episodes, seeds=args.seeds, robots=args.robots, episode_s=args.episode_s)
    if args.scenario == "paper" and args.results_md is None:  # checked like a given one, before the work
        from reasan.eval.paper import DEFAULT_RESULTS_MD

        args.results_md = DEFAULT_RESULTS_MD
    for flag, suffix in (("out", ".json"), ("plot", ".png"), ("video", ".mp4"), ("results_md", ".md"), ("render", ".png")):
        check_output(getattr(args, flag), suffix, "--" + flag.replace("_", "-"))
    if args.scene is not None:
        return render_scene_png(args.scene, args.render or Path(f"{args.scene}.png"), args.seed)
    if args.scenario is None:
        raise ReasanError(f"no scenario given; valid scenarios: {', '.join(SCENARIOS)} (or --scene NAME --render FILE.png)")
    if args.scenario not in SCENARIOS:
        raise ReasanError(f"unknown scenario {args.scenario!r}; valid scenarios: {', '.join(SCENARIOS)}")
    if args.terrain is not None and args.scenario != "walk":
        raise ReasanError(f"--terrain applies to walk only, not {args.scenario!r}; drop it")
    if args.scenario in SHIELD_SCENARIOS or args.scenario in NAV_SCENARIOS or args.scenario == "paper":
        if args.scenario in SHIELD_SCENARIOS:
            args.episodes = 100 if args.episodes is None else args.episodes
            summary = run_shield_scenarios(args)
        elif args.scenario == "paper":
            summary = run_paper(args, argv)
        else:
            summary = run_nav_scenario(args)
        if args.out is not None:
            write_results(args, summary, _model_paths(args))
        return None
    from reasan.policies.runners import load_policy
    from reasan.eval import walk

    terrain = check_terrain_flag(args.terrain)
    path = args.policy or default_loco_model()
    if args.eval:
        args.episodes = 100 if args.episodes is None else args.episodes
        policy = load_policy(path, batch=args.episodes)
        summary = walk.run_benchmark(policy, episodes=args.episodes, seed=args.seed, terrain=terrain)
        print_benchmark(summary)
    else:
        policy = load_policy(path, batch=1)
        recorder = None
        if args.video is not None:
            from reasan.eval import captions
            from reasan.eval.video import VideoRecorder

            recorder = VideoRecorder(args.video, policy_hz=1.0 / go2.POLICY_DT_S, caption=captions.walk)
        try:
            results, falls = walk.run_tour(policy, seed=args.seed, frame_callback=recorder and recorder.capture,
                                           terrain=terrain)
        finally:
            if recorder is not None:
                recorder.close()
        print_tour(results, falls)
        summary = {"segments": [vars(r) for r in results], "falls": falls, "terrain": terrain}
        if recorder is not None:
            print(f"video: {args.video}")
    if args.out is not None:
        write_results(args, summary, {"loco": path})


def write_results(args, summary: dict, models: dict) -> None:
    """--out: strict JSON with the run's seeds, the models (path and sha256) it used and how often MuJoCo warned."""
    from reasan.sim.mujoco_log import warnings_seen

    run = {"scenario": args.scenario, "seed": args.seed, "seeds": args.seeds, "episodes": args.episodes,
           "models_dir": str(args.models_dir or MODELS_DIR),
           "models": {k: model_record(v) for k, v in models.items() if v is not None},
           "mujoco_warnings": warnings_seen()[0]}
    write_json(args.out, {**summary, "run": run})
    print(f"results (JSON): {args.out}")


if __name__ == "__main__":
    main()
