"""Fit the kinematic fidelity's velocity response (reasan.sim.kinematic.ResponseModel) from the physics loco policy.

Step responses: the frozen loco policy walks Go2s in CPU MuJoCo (domain randomisation on, pushes off); each
world stands for STAND_S, then holds one command for HOLD_S: one component at a grid value across the loco
limits, the others zero (several worlds per grid value). Per component:
- steady state: mean velocity over the last SETTLED_S of the hold;
- rate: least squares of the one-step change against the gap to that steady state over the hold;
- noise: std of the residual of that fit.
"""

from __future__ import annotations

import time
from pathlib import Path

import torch

from reasan.interface import LOCO_COMMAND_LIMITS
from reasan.sim.kinematic import ResponseModel
from reasan.tasks.bodies import PhysicsBody

GRID_POINTS = 13
STAND_S = 0.5
HOLD_S = 5.0
SETTLED_S = 1.5


def fit_response(loco_model: Path, repeats: int = 4, seed: int = 0, backend: str | None = "cpu",
                 progress: bool = True) -> ResponseModel:
    """Step responses of 3 components x GRID_POINTS commands x ``repeats`` worlds, fitted per component."""
    n = 3 * GRID_POINTS * repeats
    body = PhysicsBody(n, 1, loco_model, seed, backend, "cpu", 0, domain_rand=True)
    dev, dt = body.sim.device, body.loco.step_dt
    limits = torch.tensor(LOCO_COMMAND_LIMITS, device=dev)
    grids = torch.stack([torch.linspace(-1.0, 1.0, GRID_POINTS, device=dev) * limits[k] for k in range(3)])  # (3, G)
    component = torch.arange(3, device=dev).repeat_interleave(GRID_POINTS * repeats)  # (N,)
    value = grids.flatten().repeat_interleave(repeats)  # (N,)
    held = torch.zeros(n, 3, device=dev)
    held[torch.arange(n), component] = value
    body.reset(torch.arange(n, device=dev), torch.zeros(n, device=dev))
    stand, hold = int(STAND_S / dt), int(HOLD_S / dt)
    started, trace, fallen = time.time(), [], torch.zeros(n, dtype=torch.bool, device=dev)
    for t in range(stand + hold):
        body.step(held if t >= stand else torch.zeros_like(held))
        fallen |= -body.projected_gravity[:, 2] < 0.5
        if t >= stand - 1:
            v = torch.stack([body.base_lin_vel_b[:, 0], body.base_lin_vel_b[:, 1], body.base_ang_vel_b[:, 2]], dim=1)
            trace.append(v[torch.arange(n), component])
        if progress and (t + 1) % 100 == 0:
            print(f"fit-response: {t + 1}/{stand + hold} steps, {time.time() - started:.0f} s", flush=True)
    v = torch.stack(trace, dim=1)  # (N, hold + 1): velocity along the held component, from the switch on
    ok = ~fallen
    steady_all = v[:, -int(SETTLED_S / dt):].mean(dim=1)
    steady, rate, noise = [], [], []
    for k in range(3):
        rows = (component == k) & ok
        per_value = torch.stack([steady_all[rows & (value == g)].mean() for g in grids[k]])
        gap = (steady_all[rows][:, None] - v[rows, :-1]).flatten()
        change = (v[rows, 1:] - v[rows, :-1]).flatten()
        r = float((gap * change).sum() / gap.square().sum().clamp(min=1e-9))
        r = min(max(r, 0.01), 1.0)
        steady.append(torch.nan_to_num(per_value).tolist())
        rate.append(r)
        noise.append(float((change - r * gap).std()))
    source = {"loco_model": str(loco_model), "worlds": n, "hold_s": HOLD_S, "seed": seed,
              "fallen_worlds": int(fallen.sum()), "fit_wall_s": round(time.time() - started, 1)}
    return ResponseModel(grids.tolist(), steady, rate, noise, dt, source)
