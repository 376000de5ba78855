"""Where a nav student departs from the map expert: the student drives the nav-distill env and each step's command
is compared with the expert's label for the same state, grouped by situation (``scripts/imitation_gap.py``).

A map-free student sees the goal and its rays; the expert also sees the map's path. Where the two disagree on the way
round an obstacle or through a maze junction, imitation (a mean-squared error) averages the expert's choices: the
student's velocity points between them and is shorter. The table shows where that happens.
"""

from __future__ import annotations

import torch

from reasan.experts.nav_expert import unpack
from reasan.tasks.nav import MAZE

COLUMNS = ("steps", "speed_student_m_s", "speed_expert_m_s", "velocity_error_m_s", "angle_deg", "yaw_rate_student_rad_s",
           "yaw_rate_expert_rad_s", "expert_at_yaw_limit")


def _situations(clearance_m, goal_m, hold, maze) -> dict[str, torch.Tensor]:
    going = ~hold & (goal_m > 2.0)
    return {"all": torch.ones_like(hold),
            "going, Scatter, clearance > 1 m": going & ~maze & (clearance_m > 1.0),
            "going, Scatter, clearance 0.5-1 m": going & ~maze & (clearance_m > 0.5) & (clearance_m <= 1.0),
            "going, Maze": going & maze,
            "Hold": hold,
            "near the goal (< 2 m), not Hold": ~hold & (goal_m <= 2.0)}


def measure_gap(alg, env, steps: int, yaw_limit_rad_s: float, expert_drives: bool = False) -> dict[str, dict]:
    """{situation: {column: value}} over ``steps`` steps of a NavEnv with an expert group and rsl-rl's Distillation
    ``alg`` (its student and teacher); the student drives unless ``expert_drives``."""
    obs, rows = env.get_observations(), []
    with torch.inference_mode():
        for _ in range(steps):
            student = alg.act(obs)
            expert = alg.transition.privileged_actions
            if expert_drives:
                student = expert
            goal_b, clearance_m, _, _ = unpack(obs["expert"])
            turn = torch.atan2(student[:, 1], student[:, 0]) - torch.atan2(expert[:, 1], expert[:, 0])
            turn = torch.where(student[:, :2].norm(dim=1) * expert[:, :2].norm(dim=1) > 1e-6, turn, torch.zeros_like(turn))
            rows.append((torch.stack([student[:, :2].norm(dim=1), expert[:, :2].norm(dim=1),
                                      (student[:, :2] - expert[:, :2]).norm(dim=1),
                                      torch.atan2(torch.sin(turn), torch.cos(turn)).abs().rad2deg(),
                                      student[:, 2].abs(), expert[:, 2].abs(),
                                      (expert[:, 2].abs() >= 0.97 * yaw_limit_rad_s).float()], dim=1),
                         clearance_m, goal_b.norm(dim=1), ~env.guidance_on, env.env_type == MAZE))
            obs, _, _, _ = env.step(student)
    values = torch.cat([r[0] for r in rows])
    masks = _situations(*(torch.cat([r[i] for r in rows]) for i in range(1, 5)))
    return {name: dict(zip(COLUMNS, [int(m.sum())] + values[m].mean(dim=0).tolist()))
            for name, m in masks.items() if m.any()}


def format_gap(table: dict[str, dict]) -> str:
    head = f"{'situation':<36} {'steps':>7} {'|v| student':>11} {'|v| expert':>10} {'|dv|':>6} {'angle deg':>9} " \
           f"{'|wz| student':>12} {'|wz| expert':>11} {'at limit':>8}"
    lines = [head] + [f"{name:<36} {r['steps']:>7} {r['speed_student_m_s']:>11.2f} {r['speed_expert_m_s']:>10.2f} "
                      f"{r['velocity_error_m_s']:>6.2f} {r['angle_deg']:>9.0f} {r['yaw_rate_student_rad_s']:>12.2f} "
                      f"{r['yaw_rate_expert_rad_s']:>11.2f} {r['expert_at_yaw_limit']:>8.2f}" for name, r in table.items()]
    return "\n".join(lines)
