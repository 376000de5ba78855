"""``reasan-play paper``: the paper's Table I (modular ablations in ScaSparse, ScaDense, Maze, DyMaze) and
Table II (estimator ablations in Hold) with our models, written as markdown beside the paper's numbers (by default
paper-results.md in the working folder; the repository keeps its own table in docs/results.md).

Rows and the models they need (under the models folder):

- Table I: End2End (``end2end/``: no task in this version trains one, so it is always listed as not run),
  REA-stat (``shield-stat/``, optional), REA-heu (``shield-heu/``, optional), REA (``shield/``), REASAN
  (``nav/`` + ``shield/``); Maze and DyMaze have End2End, REA and REASAN only, as in the paper.
- Table II (Hold, estimated rays): REASAN-GRU / -ConvGRU / -Agg (``estimator-gru/``, ``estimator-convgru/``,
  ``estimator-agg/``, optional) and REASAN (``estimator/``); plus our reference row with ground-truth rays.

REA and REASAN (and the estimator for Table II) must exist; optional rows whose models are missing are listed
as not run.
"""

from __future__ import annotations

import datetime
import math
from dataclasses import replace
from pathlib import Path
from typing import Callable

from reasan.errors import ReasanError
from reasan.eval import metrics
from reasan.eval import report
from reasan.eval import scenarios as sc
from reasan.eval import systems as sy
from reasan.paths import resolve_model_path

DEFAULT_RESULTS_MD = Path("paper-results.md")
"""Where `reasan-play paper` writes without --results-md: the working folder, never a tracked file."""
TABLE_I_SCENARIOS = ("scasparse", "scadense", "maze", "dymaze")

PAPER_TABLE_I = {
    "scasparse": {"End2End": ((77.8, 3.8), (22.2, 3.8), (0.0, 0.0)), "REA-stat": ((79.3, 4.0), (20.7, 4.0), (0.0, 0.0)),
                  "REA-heu": ((99.0, 1.0), (0.7, 0.8), (0.3, 0.5)), "REA": ((90.5, 2.2), (9.5, 2.2), (0.0, 0.0)),
                  "REASAN": ((91.1, 1.9), (8.9, 1.9), (0.0, 0.0))},
    "scadense": {"End2End": ((46.9, 6.1), (52.8, 6.3), (0.3, 0.5)), "REA-stat": ((65.3, 4.1), (34.7, 4.1), (0.0, 0.0)),
                 "REA-heu": ((31.1, 6.0), (6.6, 2.2), (62.3, 6.7)), "REA": ((81.9, 4.6), (18.1, 4.6), (0.0, 0.0)),
                 "REASAN": ((79.1, 4.4), (20.3, 4.3), (0.6, 0.7))},
    "maze": {"End2End": ((4.8, 3.0), (33.5, 5.7), (61.7, 4.2)), "REA": ((1.1, 2.2), (1.4, 2.7), (97.5, 3.2)),
             "REASAN": ((95.2, 2.9), (1.9, 2.6), (2.9, 2.1))},
    "dymaze": {"End2End": ((6.8, 3.1), (60.0, 4.5), (33.2, 3.3)), "REA": ((1.2, 2.0), (20.9, 4.3), (77.9, 4.4)),
               "REASAN": ((68.2, 2.3), (22.0, 2.9), (9.8, 3.3))},
}
"""Paper Table I: (success, termination, timeout) %, each (mean, std)."""
PAPER_TABLE_II = {"REASAN-GRU": ((24.6, 3.4), (75.4, 3.4)), "REASAN-ConvGRU": ((64.4, 5.8), (35.6, 5.8)),
                  "REASAN-Agg": ((27.9, 5.2), (72.1, 5.2)), "REASAN": ((65.8, 3.4), (34.2, 3.4))}
"""Paper Table II (Hold): (success, termination) %, each (mean, std)."""
OPTIONAL_SHIELDS = {"REA-stat": "shield-stat", "REA-heu": "shield-heu"}
ESTIMATOR_ROWS = {"REASAN-GRU": "estimator-gru", "REASAN-ConvGRU": "estimator-convgru", "REASAN-Agg": "estimator-agg",
                  "REASAN": "estimator"}
GT_ROW = "REASAN (GT rays)"


def _relabel(system: sy.System, label: str) -> sy.System:
    return replace(system, label=label)


def table_i_systems(models_dir: Path, labels, **paths) -> tuple[list[sy.System], dict[str, str]]:
    """(systems to run, {label: why not run}) for one Table I scenario's rows ``labels``."""
    run, skipped = [], {}
    for label in labels:
        if label == "End2End":
            skipped[label] = "no End2End model: this version has no end-to-end task to train one"
        elif label in OPTIONAL_SHIELDS:
            folder = resolve_model_path(Path(models_dir) / OPTIONAL_SHIELDS[label])
            if not folder.exists():
                variant = label.split("-")[1]
                then = "" if variant == "stat" else ", then shield-stage2 --resume RUN --set env.variant=heu"
                skipped[label] = (f"no model at {folder.name}/ (train it with `reasan-train shield --set env.variant="
                                  f"{variant}`{then}, and `reasan-export RUN --out {folder}`)")
                continue
            run.append(_relabel(sy.make_systems(["rea"], models_dir, shield=folder, **paths)[0], label))
        else:
            run.append(sy.make_systems([label.lower()], models_dir, **paths)[0])
    return run, skipped


def table_ii_systems(models_dir: Path, **paths) -> tuple[list[sy.System], dict[str, str]]:
    run, skipped = [], {}
    for label, folder in ESTIMATOR_ROWS.items():
        path = paths.get("estimator") if label == "REASAN" and paths.get("estimator") else Path(models_dir) / folder
        path = resolve_model_path(path)
        if label != "REASAN" and not path.exists():
            variant = folder.split("-")[1]
            skipped[label] = (f"no model at {folder}/ (train it with `reasan-train estimator --data DATA --variant "
                              f"{variant} --export {path}`)")
            continue
        rest = {k: v for k, v in paths.items() if k != "estimator"}
        run.append(_relabel(sy.make_systems(["reasan"], models_dir, estimator=path, rays="estimator", **rest)[0], label))
    return run, skipped


def run_paper(models_dir: Path, episodes: int, seeds: tuple[int, ...], episode_s: float | None = None,
              onnx: bool = False, progress: Callable[[str], None] | None = None, scenarios=TABLE_I_SCENARIOS,
              **paths) -> dict:
    """Every runnable row; {"config", "table_i": {scenario: {label: summary | {"skipped": why}}}, "table_ii": ...}."""
    if episodes < 1 or not seeds:
        raise ReasanError(f"--episodes and --seeds must be at least 1 (got {episodes} and {len(seeds)})")
    paths = {k: v for k, v in paths.items() if v is not None}
    plan = {name: table_i_systems(models_dir, PAPER_TABLE_I[name], **paths) for name in scenarios}
    hold_systems, hold_skipped = table_ii_systems(models_dir, **paths)
    gt = _relabel(sy.make_systems(["reasan"], models_dir, **{k: v for k, v in paths.items() if k != "estimator"})[0],
                  GT_ROW)
    base = dict(episodes=episodes, seeds=tuple(seeds), episode_s=episode_s, onnx=onnx)
    out = {"config": {"models_dir": str(models_dir), "episodes": episodes, "seeds": list(seeds),
                      "episode_s": {n: sy.ScenarioCfg(scenario=n, episode_s=episode_s).duration_s
                                    for n in (*scenarios, "hold")}, "onnx": onnx,
                      "date": datetime.date.today().isoformat()},
           "table_i": {}, "table_ii": {}}
    for name, (systems, skipped) in plan.items():
        result = sc.run_scenario(sy.ScenarioCfg(scenario=name, **base), systems, progress=progress, keep_trace=False)
        rows = {label: result["systems"].get(label, {"skipped": skipped.get(label, "")})
                for label in PAPER_TABLE_I[name]}
        out["table_i"][name] = rows
        if progress is not None:
            progress(report.format_results(result))
    result = sc.run_scenario(sy.ScenarioCfg(scenario="hold", rays="estimator", **base), hold_systems,
                             progress=progress, keep_trace=False)
    rows = {label: result["systems"].get(label, {"skipped": hold_skipped.get(label, "")}) for label in ESTIMATOR_ROWS}
    ref = sc.run_scenario(sy.ScenarioCfg(scenario="hold", **base), [gt], progress=progress, keep_trace=False)
    rows[GT_ROW] = ref["systems"][GT_ROW]
    out["table_ii"]["hold"] = rows
    out["models"] = _models_used([*(s for systems, _ in plan.values() for s in systems), *hold_systems, gt])
    return out


def _models_used(systems: list[sy.System]) -> dict[str, str]:
    """{model name (folder/file, never a machine path): "module, sha256 <digest>"} of every model the rows ran."""
    from reasan.artifacts import resolve_model_file, sha256_file

    seen, named = set(), {}
    for s in systems:
        for module in ("loco", "shield", "nav", "estimator"):
            path = getattr(s, module)
            if path is None or str(path) in seen:
                continue
            seen.add(str(path))
            kind = "estimator" if module == "estimator" else "policy"
            file = None
            for form in ("torch", "onnx"):  # the form the batched evaluation runs first
                try:
                    file = resolve_model_file(path, kind, form)
                    break
                except ReasanError:
                    continue
            name = Path(path).name if file is None else f"{file.parent.name}/{file.name}"
            named[name] = f"{module}, sha256 {sha256_file(file)}" if file else f"{module}, not found"
    return named


# -- reports ---------------------------------------------------------------------------------------------
def _ours(stats: dict, key: str) -> str:
    return metrics.format_mean_std(stats[key]) if key in stats else "-"


def _paper(pair) -> str:
    return f"{pair[0]:.1f} ± {pair[1]:.1f}"


def _fmt(stats: dict, key: str, digits: int) -> str:
    return metrics.format_mean_std(stats[key], digits) if key in stats else "-"


def format_paper(out: dict) -> str:
    """Both tables as text (stdout)."""
    lines = []
    keys = ("success_percent", "termination_percent", "timeout_percent")
    for name, rows in out["table_i"].items():
        lines.append(f"Table I / {name}: ours (succ, term, TO %) | paper")
        for label, stats in rows.items():
            if "skipped" in stats:
                lines.append(f"  {label:<16} not run: {stats['skipped']}")
                continue
            ours = "  ".join(_ours(stats, k).rjust(13) for k in keys)
            paper = "  ".join(_paper(p) for p in PAPER_TABLE_I[name][label])
            lines.append(f"  {label:<16} {ours} | {paper}")
    lines.append("Table II / hold (estimated rays): ours (succ, term %) | paper")
    for label, stats in out["table_ii"]["hold"].items():
        if "skipped" in stats:
            lines.append(f"  {label:<16} not run: {stats['skipped']}")
            continue
        ours = "  ".join(_ours(stats, k).rjust(13) for k in keys[:2])
        paper = "  ".join(_paper(p) for p in PAPER_TABLE_II[label]) if label in PAPER_TABLE_II else "(ours only)"
        lines.append(f"  {label:<16} {ours} | {paper}")
    return "\n".join(lines)


def results_markdown(out: dict, command: str) -> str:
    cfg = out["config"]
    md = ["# Results: our numbers beside the paper's", "",
          f"Generated by `{command}` on {cfg['date']} (CPU MuJoCo, {cfg['episodes']} episodes x "
          f"{len(cfg['seeds'])} seed(s) {cfg['seeds']} per row; mean ± std over seeds; the paper: 10 rollouts per "
          f"setting in IsaacSim). Episode times: "
          + ", ".join(f"{k} {v:g} s" for k, v in cfg["episode_s"].items())
          + (". Policies run as ONNX pipelines, one per world." if cfg["onnx"] else ". Policies run batched (policy.pt)."),
          "", "How to read it: success = within 1 m of the goal in time; termination = a collision (an undesired body "
          "pressing > 1 N) or a fall; timeout otherwise. Scenes, obstacle motion and the goal-direction command of "
          "REA come from `reasan/eval/scenarios.py` (its docstring); the paper's scenes are IsaacSim ones, so "
          "the numbers compare in tendency, not digit for digit.", "",
          "## Table I: modular ablations", "",
          "| scenario | system | succ. % (ours) | term. % (ours) | TO % (ours) | succ. % (paper) | term. % (paper) "
          "| TO % (paper) | coll/min | time to goal s | min clearance m |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    keys = ("success_percent", "termination_percent", "timeout_percent")
    for name, rows in out["table_i"].items():
        for label, stats in rows.items():
            paper = " | ".join(_paper(p) for p in PAPER_TABLE_I[name][label])
            if "skipped" in stats:
                md.append(f"| {name} | {label} | not run: {stats['skipped']} | | | {paper} | | | |")
                continue
            ours = " | ".join(_ours(stats, k) for k in keys)
            md.append(f"| {name} | {label} | {ours} | {paper} | {_fmt(stats, 'collisions_per_min', 2)} | "
                      f"{_fmt(stats, 'time_to_goal_s', 1)} | {_fmt(stats, 'min_clearance_m', 2)} |")
    md += ["", "## Table II: exteroceptive estimator ablations (Hold, rays from simulated Mid-360 grids)", "",
           "| system | succ. % (ours) | term. % (ours) | succ. % (paper) | term. % (paper) | coll/min | min clearance m |",
           "|---|---|---|---|---|---|---|"]
    for label, stats in out["table_ii"]["hold"].items():
        paper = " | ".join(_paper(p) for p in PAPER_TABLE_II[label]) if label in PAPER_TABLE_II else "(not in the paper) |"
        if "skipped" in stats:
            md.append(f"| {label} | not run: {stats['skipped']} | | {paper} | | |")
            continue
        ours = " | ".join(_ours(stats, k) for k in keys[:2])
        md.append(f"| {label} | {ours} | {paper} | {_fmt(stats, 'collisions_per_min', 2)} | "
                  f"{_fmt(stats, 'min_clearance_m', 2)} |")
    md += ["", "## Models", ""] + [f"- `{path}`: {what}" for path, what in out.get("models", {}).items()]
    unstable = [(t, n, label, s["unstable_episodes"]["mean"]) for t in ("table_i", "table_ii")
                for n, rows in out[t].items() for label, s in rows.items()
                if math.isfinite(s.get("unstable_episodes", {}).get("mean", math.nan))
                and s["unstable_episodes"]["mean"] > 0]
    if unstable:
        md += ["", "Sim failures left out (mean per seed): "
               + ", ".join(f"{n}/{label} {v:g}" for _, n, label, v in unstable)]
    return "\n".join(md) + "\n"


def write_results_md(out: dict, path: Path, command: str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(results_markdown(out, command))
    return path
