"""Text tables and JSON of a scenario run."""

from __future__ import annotations

from reasan.eval import metrics

COLUMNS = (("success_percent", "succ %", 1), ("termination_percent", "term %", 1), ("timeout_percent", "TO %", 1),
           ("collisions_per_min", "coll/min", 2), ("time_to_goal_s", "to goal s", 1),
           ("min_clearance_m", "min clear m", 2))
MULTI_COLUMNS = (("traversals_per_min", "trav/min", 2), ("robot_collisions", "robot coll", 1),
                 ("reactions", "reactions", 1), ("reaction_distance_m", "react dist m", 2),
                 ("min_robot_distance_m", "min robot m", 2))


def format_rows(rows: list[tuple[str, dict]], columns=COLUMNS) -> str:
    """Text table: rows (label, {metric: summary}) x columns (metric, header, digits)."""
    cells = [[label] + [metrics.format_mean_std(stats[key], digits) if key in stats else "-"
                        for key, _, digits in columns] for label, stats in rows]
    header = [""] + [h for _, h, _ in columns]
    widths = [max(len(r[i]) for r in cells + [header]) for i in range(len(header))]
    lines = ["  ".join([header[0].ljust(widths[0])] + [h.rjust(w) for h, w in zip(header[1:], widths[1:])]).rstrip(),
             "  ".join("-" * w for w in widths)]
    lines += ["  ".join([r[0].ljust(widths[0])] + [c.rjust(w) for c, w in zip(r[1:], widths[1:])]) for r in cells]
    return "\n".join(lines)


def format_results(result: dict) -> str:
    cfg = result["config"]
    seeds = cfg["seeds"]
    n = cfg["episodes"] * (cfg["robots"] if result["scenario"] == "multirobot" else 1)
    title = (f"{result['scenario']}: {n} {'robot-episodes' if result['scenario'] == 'multirobot' else 'episodes'} x "
             f"{len(seeds)} seed(s) {list(seeds)}, {cfg['episode_s']:g} s, {cfg['rays']} rays"
             f"{', ONNX pipeline' if cfg['onnx'] else ''}; mean ± std over seeds")
    rows = list(result["systems"].items())
    cols = COLUMNS + (MULTI_COLUMNS if result["scenario"] == "multirobot" else ())
    text = title + "\n" + format_rows(rows, cols)
    broken = {lab: int(round(s["unstable_episodes"]["mean"] * len(seeds))) for lab, s in rows}
    broken = {k: v for k, v in broken.items() if v}
    return text + (f"\nsim failures left out: {broken}" if broken else "")


def jsonable(result: dict) -> dict:
    """The result without its traces."""
    return {k: v for k, v in result.items() if k != "traces"}
