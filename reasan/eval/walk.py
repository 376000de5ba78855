"""Locomotion evaluation in CPU MuJoCo: a scripted command tour and the randomised tracking benchmark, on flat
ground (the default) or on a terrain of reasan.scene.terrain (robots spread evenly over its difficulty rows)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from reasan.deploy.policy import Policy
from reasan.errors import ReasanError
from reasan.progress import sim_bar
from reasan.tasks.loco import LocoEnv
from reasan.tasks.loco_cfg import LocoEnvCfg
from reasan.tasks.loco_rough import LocoRoughEnv, LocoRoughEnvCfg


@dataclass(frozen=True)
class Segment:
    name: str
    command: tuple[float, float, float]
    """(v_x m/s, v_y m/s, w_z rad/s)."""
    duration_s: float


WALK_TOUR = (
    Segment("stand", (0.0, 0.0, 0.0), 2.0),
    Segment("forward 0.5", (0.5, 0.0, 0.0), 3.0),
    Segment("forward 1.5", (1.5, 0.0, 0.0), 3.0),
    Segment("forward 2.5", (2.5, 0.0, 0.0), 3.0),
    Segment("backward 1.0", (-1.0, 0.0, 0.0), 3.0),
    Segment("left 1.0", (0.0, 1.0, 0.0), 3.0),
    Segment("right 1.0", (0.0, -1.0, 0.0), 3.0),
    Segment("turn left 2.0", (0.0, 0.0, 2.0), 3.0),
    Segment("arc", (1.0, 0.0, -1.0), 3.0),
    Segment("stand", (0.0, 0.0, 0.0), 2.0),
)
SETTLE_S = 1.0
"""Time after a command change excluded from the tracking error."""


@dataclass
class TrackingResult:
    name: str
    command: tuple[float, float, float]
    mean_velocity: tuple[float, float, float]
    lin_error_m_s: float
    yaw_error_rad_s: float


def eval_env_cfg(num_envs: int, episode_length_s: float, randomize: bool, seed: int,
                 terrain: str = "flat") -> LocoEnvCfg:
    """The plain loco cfg on flat ground; on another terrain kind its default tiles (TerrainCfg), robots held on
    rows spread evenly over the difficulties (one robot: the middle row)."""
    if terrain == "flat":
        cfg = LocoEnvCfg(num_envs=num_envs, seed=seed, backend="cpu", episode_length_s=episode_length_s)
    else:
        cfg = LocoRoughEnvCfg(num_envs=num_envs, seed=seed, backend="cpu", episode_length_s=episode_length_s,
                              terrain_curriculum=False)
        cfg.terrain.kind = terrain
    cfg.domain_rand.enabled = randomize
    cfg.noise.enabled = randomize
    return cfg


def make_env(cfg: LocoEnvCfg) -> LocoEnv:
    return LocoRoughEnv(cfg) if isinstance(cfg, LocoRoughEnvCfg) else LocoEnv(cfg)


def check_policy(policy: Policy, env: LocoEnv) -> None:
    if policy.family != "loco":
        raise ReasanError(f"walk needs a locomotion policy, got one of task family {policy.family!r}")
    policy.check_obs_dim(int(env.get_observations()["actor"].shape[1]), "the loco task")


def run_tour(policy: Policy, segments=WALK_TOUR, seed: int = 0, frame_callback=None,
             terrain: str = "flat") -> tuple[list[TrackingResult], int]:
    """Drive one robot through ``segments`` on ``terrain`` (a TerrainCfg kind); return per-segment tracking and
    the number of falls.

    ``frame_callback(env)`` is called after every policy step (for video)."""
    total_s = sum(s.duration_s for s in segments)
    env = make_env(eval_env_cfg(1, total_s + 1.0, randomize=False, seed=seed, terrain=terrain))
    check_policy(policy, env)
    policy.reset()
    results, falls = [], 0
    sim = sim_bar(total_s, "walk tour")
    for seg in segments:
        obs = env.set_commands(torch.tensor([seg.command]))
        n_steps = int(round(seg.duration_s / env.step_dt))
        settle = int(round(SETTLE_S / env.step_dt))
        vel_sum, lin_err, yaw_err, count = torch.zeros(3), 0.0, 0.0, 0
        for k in range(n_steps):
            obs, _, dones, _ = env.step(policy.act(obs["actor"]))
            sim.update(env.step_dt)
            if frame_callback is not None:
                frame_callback(env)
            if bool(dones[0]):
                falls += 1
                policy.reset(dones)
                obs = env.set_commands(torch.tensor([seg.command]))
                continue
            if k >= settle:
                vel = torch.cat([env.base_lin_vel_b[0, :2], env.base_ang_vel_b[0, 2:]])
                vel_sum += vel
                lin_err += float(torch.linalg.vector_norm(vel[:2] - torch.tensor(seg.command[:2])))
                yaw_err += abs(float(vel[2]) - seg.command[2])
                count += 1
        count = max(count, 1)
        mean = tuple(float(v) for v in vel_sum / count)
        results.append(TrackingResult(seg.name, seg.command, mean, lin_err / count, yaw_err / count))
    sim.close()
    return results, falls


EVAL_CATEGORIES = {
    "walk |v|<=1.5": lambda u: (1.5 * math.sqrt(u[0]) * math.cos(2 * math.pi * u[1]),
                                1.0 * math.sqrt(u[0]) * math.sin(2 * math.pi * u[1]), 0.0),
    "forward 2.5": lambda u: (2.5, 0.0, 0.0),
    "backward -1.0": lambda u: (-1.0, 0.0, 0.0),
    "lateral +-1.0": lambda u: (0.0, 1.0 if u[0] < 0.5 else -1.0, 0.0),
    "yaw |wz|<=2": lambda u: (0.0, 0.0, 4.0 * u[0] - 2.0),
}
"""Command families of the tracking benchmark: u is a pair of uniform numbers in [0, 1)."""
BARS = {"walk |v|<=1.5": (0.15, None), "forward 2.5": (0.30, None), "backward -1.0": (0.20, None),
        "lateral +-1.0": (0.20, None), "yaw |wz|<=2": (None, 0.2)}
"""Pass bars per family: (max mean linear error m/s, max mean yaw-rate error rad/s)."""
MAX_FALLS_PERCENT = 1.0
"""The benchmark passes only with fewer falls than this (percent of robots)."""


def run_benchmark(policy: Policy, episodes: int = 100, episode_s: float = 20.0, segment_s: float = 4.0,
                  seed: int = 0, terrain: str = "flat") -> dict:
    """``episodes`` robots in parallel (randomised dynamics, pushes, sensor noise) on ``terrain``, each commanded
    through ``episode_s / segment_s`` segments drawn from EVAL_CATEGORIES; returns mean errors per family and falls."""
    env = make_env(eval_env_cfg(episodes, episode_s + 1.0, randomize=True, seed=seed, terrain=terrain))
    check_policy(policy, env)
    gen = torch.Generator().manual_seed(seed)
    names = list(EVAL_CATEGORIES)
    policy.reset()
    n_seg = int(round(episode_s / segment_s))
    seg_steps, settle = int(round(segment_s / env.step_dt)), int(round(SETTLE_S / env.step_dt))
    lin_err = {n: [] for n in names}
    yaw_err = {n: [] for n in names}
    fell = torch.zeros(episodes, dtype=torch.bool)
    sim = sim_bar(n_seg * segment_s, f"walk benchmark ({episodes} robots)")
    for _ in range(n_seg):
        cat = torch.randint(0, len(names), (episodes,), generator=gen)
        u = torch.rand(episodes, 2, generator=gen)
        cmd = torch.tensor([EVAL_CATEGORIES[names[c]](u[i].tolist()) for i, c in enumerate(cat.tolist())])
        obs = env.set_commands(cmd)
        acc_lin, acc_yaw = torch.zeros(episodes), torch.zeros(episodes)
        for k in range(seg_steps):
            obs, _, dones, extras = env.step(policy.act(obs["actor"]))
            sim.update(env.step_dt)
            if bool(dones.any()):
                fell |= dones & ~extras["time_outs"]
                policy.reset(dones)
                obs = env.set_commands(cmd)
            if k >= settle:
                acc_lin += torch.linalg.vector_norm(env.base_lin_vel_b[:, :2] - cmd[:, :2], dim=1)
                acc_yaw += (env.base_ang_vel_b[:, 2] - cmd[:, 2]).abs()
        valid = ~fell
        for i in valid.nonzero().squeeze(-1).tolist():
            lin_err[names[cat[i]]].append(float(acc_lin[i]) / (seg_steps - settle))
            yaw_err[names[cat[i]]].append(float(acc_yaw[i]) / (seg_steps - settle))
    sim.close()
    table = {}
    for n in names:
        lin = sum(lin_err[n]) / len(lin_err[n]) if lin_err[n] else float("nan")
        yaw = sum(yaw_err[n]) / len(yaw_err[n]) if yaw_err[n] else float("nan")
        bar_lin, bar_yaw = BARS[n]
        ok = (bar_lin is None or lin <= bar_lin) and (bar_yaw is None or yaw <= bar_yaw)
        table[n] = {"segments": len(lin_err[n]), "lin_error_m_s": lin, "yaw_error_rad_s": yaw,
                    "bar_lin_m_s": bar_lin, "bar_yaw_rad_s": bar_yaw, "pass": bool(ok)}
    falls_percent = 100.0 * float(fell.float().mean())
    return {"episodes": episodes, "episode_s": episode_s, "terrain": terrain, "falls_percent": falls_percent,
            "max_falls_percent": MAX_FALLS_PERCENT, "falls_pass": falls_percent < MAX_FALLS_PERCENT,
            "pass": falls_percent < MAX_FALLS_PERCENT and all(row["pass"] for row in table.values()), "families": table}
