"""Fit the kinematic fidelity's velocity response (reasan.sim.kinematic.ResponseModel) from the physics loco policy.

The frozen loco policy walks N Go2s in CPU MuJoCo (domain randomisation on, pushes off) under commands held
for U(1, 3) s, drawn inside the loco limits with each component zeroed at random. Per component:
- steady state: mean velocity over the held phase after the first 1.5 s, binned by the commanded value;
- rate: least squares of the one-step change against the gap to the steady state;
- noise: std of the residual of that fit.
"""

from __future__ import annotations

import time
from pathlib import Path

import torch

from reasan.errors import ReasanError
from reasan.policies.frozen import LOCO_COMMAND_LIMITS
from reasan.sim.kinematic import ResponseModel, _interp_uniform
from reasan.tasks.bodies import PhysicsBody

GRID_POINTS = 13
SETTLE_S = 1.5


def fit_response(loco_model: Path, num_envs: int = 256, seconds: float = 40.0, seed: int = 0,
                 backend: str | None = "cpu", progress: bool = True) -> ResponseModel:
    """Drive the loco policy for ``seconds`` simulated seconds in ``num_envs`` worlds and fit the response."""
    body = PhysicsBody(num_envs, 1, loco_model, seed, backend, "cpu", 0, domain_rand=True)
    dev, dt = body.sim.device, body.loco.step_dt
    gen = torch.Generator(device=dev).manual_seed(seed)
    limits = torch.tensor(LOCO_COMMAND_LIMITS, device=dev)
    lows = torch.tensor([-1.0, -limits[1], -limits[2]], device=dev)  # the loco trained v_x >= -1 m/s

    def draw(k: int) -> torch.Tensor:
        u = torch.rand(k, 3, generator=gen, device=dev)
        cmd = lows + u * (limits - lows)
        return cmd * (torch.rand(k, 3, generator=gen, device=dev) < 0.7)

    all_ids = torch.arange(num_envs, device=dev)
    body.reset(all_ids, torch.zeros(num_envs, device=dev))
    command, held_s, hold_for_s = draw(num_envs), torch.zeros(num_envs, device=dev), torch.empty(num_envs, device=dev)
    hold_for_s.uniform_(2.0, 5.0, generator=gen)
    cmds, vels, settled, alive = [], [], [], []
    steps = int(seconds / dt)
    started = time.time()
    for t in range(steps):
        v_now = torch.stack([body.base_lin_vel_b[:, 0], body.base_lin_vel_b[:, 1], body.base_ang_vel_b[:, 2]], 1)
        unstable = body.step(command)
        fallen = unstable | (-body.projected_gravity[:, 2] < 0.5)
        cmds.append(command.clone())
        vels.append(v_now)
        settled.append(held_s >= SETTLE_S)
        alive.append(~fallen)
        held_s += dt
        due = (held_s >= hold_for_s) | fallen
        if bool(due.any()):
            ids = due.nonzero().squeeze(-1)
            command[ids] = draw(int(ids.numel()))
            held_s[ids] = 0.0
            hold_for_s[ids] = torch.empty(int(ids.numel()), device=dev).uniform_(2.0, 5.0, generator=gen)
        if bool(fallen.any()):
            ids = fallen.nonzero().squeeze(-1)
            body.reset(ids, torch.zeros(int(ids.numel()), device=dev))
        if progress and (t + 1) % 250 == 0:
            print(f"fit-response: {t + 1}/{steps} steps, {time.time() - started:.0f} s", flush=True)
    c, v = torch.stack(cmds), torch.stack(vels)  # (T, N, 3): command during step t, velocity before it
    ok = torch.stack(alive)
    ok_pair = ok[:-1] & ok[1:] & (c[:-1] == c[1:]).all(-1)  # v_t -> v_{t+1} under one held command
    if int(ok_pair.sum()) < 1000:
        raise ReasanError("too few valid samples to fit the response; is the loco policy falling over?")
    grid, steady, rate, noise = [], [], [], []
    keep = torch.stack(settled) & ok
    for k in range(3):
        g = torch.linspace(-limits[k], limits[k], GRID_POINTS, device=dev)
        ck, vk = c[..., k][keep], v[..., k][keep]
        # soft binning: each sample votes for its two neighbouring grid points
        pos = ((ck - g[0]) / (g[-1] - g[0]) * (GRID_POINTS - 1)).clamp(0, GRID_POINTS - 1 - 1e-6)
        i, frac = pos.floor().long(), pos - pos.floor()
        weight = torch.zeros(GRID_POINTS, device=dev).index_add_(0, i, 1 - frac).index_add_(0, i + 1, frac)
        total = torch.zeros(GRID_POINTS, device=dev).index_add_(0, i, (1 - frac) * vk).index_add_(0, i + 1, frac * vk)
        # grid points the loco never saw held (e.g. v_x < -1) copy their nearest seen neighbour
        seen = weight > 5.0
        values = torch.where(seen, total / weight.clamp(min=1e-6), torch.zeros_like(total))
        idx = torch.arange(GRID_POINTS, device=dev)
        seen_idx = idx[seen]
        nearest = seen_idx[(idx[:, None] - seen_idx[None, :]).abs().argmin(dim=1)]
        values = values[nearest]
        target = _interp_uniform(c[:-1, :, k][ok_pair], g, values)
        v0, v1 = v[:-1, :, k][ok_pair], v[1:, :, k][ok_pair]
        gap, change = target - v0, v1 - v0
        r = float((gap * change).sum() / gap.square().sum().clamp(min=1e-9))
        r = min(max(r, 0.01), 1.0)
        grid.append(g.tolist())
        steady.append(values.tolist())
        rate.append(r)
        noise.append(float((change - r * gap).std()))
    source = {"loco_model": str(loco_model), "num_envs": num_envs, "seconds": seconds, "seed": seed,
              "samples": int(ok_pair.sum()), "fit_wall_s": round(time.time() - started, 1)}
    return ResponseModel(grid, steady, rate, noise, dt, source)
