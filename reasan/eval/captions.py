"""Caption lines of the videos (reasan.eval.video): world 0's command as it is played, and what the robot does."""

from __future__ import annotations

import torch


def _cmd(v: torch.Tensor) -> str:
    v = v.detach().cpu().tolist()
    return f"v_x {v[0]:+.2f} m/s  v_y {v[1]:+.2f} m/s  w_z {v[2]:+.2f} rad/s"


def _measured(body) -> str:
    vel = torch.cat([body.base_lin_vel_b[0, :2].cpu(), body.base_ang_vel_b[0, 2:].cpu()])
    return f"measured  {_cmd(vel)}"


def walk(env) -> list[str]:
    """A loco env (reasan.tasks.loco.LocoEnv): the command and the measured base velocity."""
    return [f"command   {_cmd(env.commands[0])}", _measured(env)]


def shield(env) -> list[str]:
    """A shield env (reasan.tasks.shield.ShieldEnv): the command going into the shield, and the robot's velocity."""
    return [f"command in  {_cmd(env.commands[0])}", _measured(env.body)]


def scenario(worlds) -> list[str]:
    """Navigation worlds (reasan.eval.scenarios.ScenarioWorlds): the command before and after the shield."""
    return [f"command {_cmd(worlds.command[0])}", f"to loco {_cmd(worlds.output[0])}", _measured(worlds.inner)]
