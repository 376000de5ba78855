"""Evaluation metrics as pure functions over plain numbers, and a text table of them.

Rates are percentages of episodes, reported per seed and summarised as mean +- std over seeds (the
paper's Table I format). Every summary is a JSON-able dict {"mean", "std", "per_seed"}; the std is the
population std over seeds (0 for a single seed).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

OUTCOMES = ("success", "termination", "timeout")
"""Table I episode outcomes (navigation: reached / died / ran out of time)."""
TERMINATION_REASONS = ("collision", "base_contact", "tilt")
"""What ended a terminated navigation episode (the first that applies, in this order)."""


def percent(flags: Iterable) -> float:
    """Share of true values in percent (nan for an empty input)."""
    values = [bool(f) for f in flags]
    return 100.0 * sum(values) / len(values) if values else math.nan


def outcome_percentages(labels: Sequence[str], names: Sequence[str] = OUTCOMES) -> dict[str, float]:
    """Per-episode outcome labels -> {name: percent of episodes}; every label must be one of ``names``."""
    unknown = sorted(set(labels) - set(names))
    if unknown:
        raise ValueError(f"unknown outcome(s) {unknown}; expected one of {list(names)}")
    return {name: percent(label == name for label in labels) for name in names}


def mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and population standard deviation (nan, nan for no values)."""
    values = [float(v) for v in values]
    if not values:
        return math.nan, math.nan
    mean = sum(values) / len(values)
    return mean, math.sqrt(sum((v - mean) ** 2 for v in values) / len(values))


def summarize(per_seed: Sequence[float]) -> dict:
    """One metric over seeds -> {"mean", "std", "per_seed"} (JSON-able)."""
    mean, std = mean_std(per_seed)
    return {"mean": mean, "std": std, "per_seed": [float(v) for v in per_seed]}


def summarize_seeds(per_seed: Sequence[Mapping[str, float]]) -> dict[str, dict]:
    """A list (one entry per seed) of {metric: value} -> {metric: summarize(values over seeds)}."""
    if not per_seed:
        return {}
    keys = list(per_seed[0])
    for entry in per_seed[1:]:
        if list(entry) != keys:
            raise ValueError(f"seeds report different metrics: {keys} vs {list(entry)}")
    return {k: summarize([entry[k] for entry in per_seed]) for k in keys}


def collisions_per_minute(collisions: float, exposure_s: float) -> float:
    """Collision events per minute of robot time (nan when nothing ran)."""
    return 60.0 * float(collisions) / exposure_s if exposure_s > 0 else math.nan


def format_mean_std(stat: Mapping | float, digits: int = 1) -> str:
    """'93.0 ± 2.1' for a summary dict, or the number alone for a plain value."""
    if isinstance(stat, Mapping):
        mean, std = stat["mean"], stat["std"]
        if math.isnan(mean):
            return "n/a"
        return f"{mean:.{digits}f} ± {std:.{digits}f}"
    return "n/a" if math.isnan(float(stat)) else f"{float(stat):.{digits}f}"


def format_table(rows: Sequence[tuple[str, Mapping[str, Mapping | float], int]], columns: Sequence[str],
                 title: str | None = None) -> str:
    """Text table: ``rows`` are (label, {column: summary dict or number}, digits); missing cells print '-'."""
    cells = [[label] + [format_mean_std(values[c], digits) if c in values else "-" for c in columns]
             for label, values, digits in rows]
    widths = [max(len(r[i]) for r in cells + [[""] + list(columns)]) for i in range(len(columns) + 1)]
    lines = [title] if title else []
    lines.append("  ".join([" " * widths[0]] + [c.rjust(w) for c, w in zip(columns, widths[1:])]).rstrip())
    lines.append("  ".join("-" * w for w in widths))
    for r in cells:
        lines.append("  ".join([r[0].ljust(widths[0])] + [c.rjust(w) for c, w in zip(r[1:], widths[1:])]))
    return "\n".join(lines)


# -- navigation scenarios ------------------------------------------------------------------------------
def _mean(values) -> float:
    values = [float(v) for v in values if math.isfinite(float(v))]
    return sum(values) / len(values) if values else math.nan


def episode_metrics(r: dict, step_dt: float, multirobot: bool) -> dict[str, float]:
    """One seed's worlds -> its metrics (rates in % of the stable episodes)."""
    valid = [i for i, o in enumerate(r["outcome"]) if o != "unstable"]
    labels = [r["outcome"][i] for i in valid]
    rates = outcome_percentages(labels, OUTCOMES)
    exposure = float(r["counted_steps"][valid].sum()) * step_dt if valid else 0.0
    out = {"success_percent": rates["success"], "termination_percent": rates["termination"],
           "timeout_percent": rates["timeout"],
           "collisions_per_min": collisions_per_minute(int(r["collisions"][valid].sum()), exposure),
           "time_to_goal_s": _mean(r["time_to_goal_s"][valid].tolist()),
           "min_clearance_m": _mean(r["min_clearance_m"][valid].tolist())}
    if multirobot:
        reactions = [d for i in valid for d in r["reaction_m"][i]]
        out.update({"traversals_per_min": 60.0 * float(r["traversals"][valid].sum()) / exposure if exposure else math.nan,
                    "robot_collisions": float(r["robot_collisions"][valid].sum()),
                    "robot_collisions_per_min": collisions_per_minute(
                        int(r["robot_collisions"][valid].sum()), exposure),
                    "reactions": float(len(reactions)),
                    "reaction_distance_m": _mean(reactions),
                    "reaction_distance_min_m": min(reactions) if reactions else math.nan,
                    "reaction_distance_max_m": max(reactions) if reactions else math.nan,
                    "min_robot_distance_m": _mean(r["min_robot_m"][valid].tolist())})
    for why in TERMINATION_REASONS:
        out[f"termination_{why}_percent"] = percent(r["reason"][i] == why for i in valid)
    out["unstable_episodes"] = float(len(r["outcome"]) - len(valid))
    return out


def summarize_finite_seeds(per_seed: list[dict[str, float]]) -> dict[str, dict]:
    """As summarize_seeds, but a metric's mean and std skip seeds where it is undefined (nan)."""
    out = {}
    for key in per_seed[0]:
        values = [float(entry[key]) for entry in per_seed]
        mean, std = mean_std([v for v in values if math.isfinite(v)])
        out[key] = {"mean": mean, "std": std, "per_seed": values}
    return out
