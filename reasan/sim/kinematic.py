"""Kinematic fidelity: the Go2 under its locomotion policy as a planar body, batched over worlds (pure torch).

The base velocity (v_x, v_y, w_z in the yaw frame) follows the command through a response fitted from the
physics loco policy (reasan.tasks.response): per component, a steady-state map of the command (piecewise
linear, so the policy's saturation and dead zones carry over) approached at a fitted per-step rate, plus
the fitted residual noise. Collisions are tested with footprint points against the same obstacle layouts
the physics uses. No MuJoCo: it runs wherever torch does, orders of magnitude faster than physics.
"""

from __future__ import annotations

import contextlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from reasan.errors import ReasanError

FOOTPRINT_XY_M = tuple((x, y) for x in (-0.32, -0.16, 0.0, 0.16, 0.32) for y in (-0.15, 0.0, 0.15))
"""Points covering the Go2's trunk, head and legs (0.64 x 0.30 m), base frame: a collision is any point inside
an obstacle footprint (the robot is 0.70 x 0.31 m with its feet, which may touch)."""
NOMINAL_BASE_HEIGHT_M = 0.30
"""Base height of the Go2 walking on flat ground (where the ray layers start)."""


@dataclass
class ResponseModel:
    """Velocity response per component c in (v_x m/s, v_y m/s, w_z rad/s).

    steady_state[c] holds the mean achieved velocity for the commands command_grid[c] (sorted, uniform);
    rate[c] is the fraction of the gap to the steady state closed per policy step of dt_s; noise_std[c]
    the std of the one-step residual. ``source`` records the loco model and fit statistics.
    """

    command_grid: list[list[float]]
    steady_state: list[list[float]]
    rate: list[float]
    noise_std: list[float]
    dt_s: float
    source: dict = field(default_factory=dict)

    def save(self, path: Path) -> None:
        Path(path).write_text(json.dumps(asdict(self), indent=1) + "\n")

    @staticmethod
    def load(path: Path) -> "ResponseModel":
        path = Path(path)
        if not path.is_file():
            raise ReasanError(f"response model {str(path)!r} not found; fit one with "
                              f"reasan-train fit-response --loco <loco model folder>")
        try:
            return ResponseModel(**json.loads(path.read_text()))
        except (TypeError, json.JSONDecodeError) as err:
            raise ReasanError(f"{str(path)!r} is not a response model ({err}); refit it with reasan-train fit-response") from None


def _interp_uniform(x: torch.Tensor, grid: torch.Tensor, values: torch.Tensor) -> torch.Tensor:
    """Piecewise-linear interpolation of x (N,) on a uniform sorted grid (G,), clamped at the ends."""
    lo, hi, g = grid[0], grid[-1], grid.numel()
    pos = ((x - lo) / (hi - lo) * (g - 1)).clamp(0.0, g - 1 - 1e-6)
    i = pos.floor().long()
    frac = pos - i
    return values[i] * (1.0 - frac) + values[i + 1] * frac


class KinematicSim:
    """N planar Go2 bodies. State: ``pos_xy_w`` (N, 2) m, ``yaw_rad`` (N,), ``vel_b`` (N, 3) = (v_x, v_y, w_z)
    in the yaw frame. ``randomize`` scales each world's rates and steady-state gains by U(1 +- randomize),
    standing in for the physics' domain randomisation."""

    backend = "kinematic"

    def __init__(self, num_worlds: int, response: ResponseModel, device="cpu", generator: torch.Generator | None = None,
                 randomize: float = 0.1, base_height_m: float = NOMINAL_BASE_HEIGHT_M):
        self.num_worlds, self.device = num_worlds, torch.device(device)
        self.response = response
        self.dt_s = response.dt_s
        self.gen = generator or torch.Generator(device=self.device).manual_seed(0)
        self.base_height_m = base_height_m
        self._grid = torch.tensor(response.command_grid, dtype=torch.float32, device=self.device)
        self._steady = torch.tensor(response.steady_state, dtype=torch.float32, device=self.device)
        self._rate = torch.tensor(response.rate, dtype=torch.float32, device=self.device)
        self._noise = torch.tensor(response.noise_std, dtype=torch.float32, device=self.device)
        n = num_worlds
        spread = lambda: 1.0 + randomize * (2.0 * torch.rand(n, 3, generator=self.gen, device=self.device) - 1.0)  # noqa: E731
        self._rate_scale, self._gain_scale = spread(), spread()
        self.pos_xy_w = torch.zeros(n, 2, device=self.device)
        self.yaw_rad = torch.zeros(n, device=self.device)
        self.vel_b = torch.zeros(n, 3, device=self.device)
        self._footprint = torch.tensor(FOOTPRINT_XY_M, dtype=torch.float32, device=self.device)

    def env_step_context(self) -> contextlib.AbstractContextManager:
        return contextlib.nullcontext()

    def reset(self, world_ids: torch.Tensor, pos_xy_w: torch.Tensor, yaw_rad: torch.Tensor) -> None:
        """Place the given worlds' robots at rest."""
        self.pos_xy_w[world_ids] = pos_xy_w.to(self.pos_xy_w)
        self.yaw_rad[world_ids] = yaw_rad.to(self.yaw_rad)
        self.vel_b.index_fill_(0, world_ids, 0.0)

    def steady_state(self, command: torch.Tensor) -> torch.Tensor:
        """(N, 3) velocity each world settles at under a held command (N, 3) (already clamped to loco limits)."""
        cols = [_interp_uniform(command[:, c], self._grid[c], self._steady[c]) for c in range(3)]
        return torch.stack(cols, dim=1) * self._gain_scale

    def time_constant_s(self) -> torch.Tensor:
        """(N, 3) each world's time constant of its velocity response per component, s (dt / rate)."""
        return self.dt_s / (self._rate * self._rate_scale).clamp(min=1e-3, max=1.0)

    def step(self, command: torch.Tensor) -> torch.Tensor:
        """One policy step under the command (N, 3); returns the (all False) unstable mask, as BatchedSim."""
        target = self.steady_state(command)
        noise = torch.randn(self.vel_b.shape, generator=self.gen, device=self.device) * self._noise
        rate = (self._rate * self._rate_scale).clamp(max=1.0)
        self.vel_b = self.vel_b + rate * (target - self.vel_b) + noise
        # integrate at the mid-step heading so that turning while walking bends the path
        mid_yaw = self.yaw_rad + 0.5 * self.vel_b[:, 2] * self.dt_s
        c, s = torch.cos(mid_yaw), torch.sin(mid_yaw)
        vx, vy = self.vel_b[:, 0], self.vel_b[:, 1]
        self.pos_xy_w = self.pos_xy_w + self.dt_s * torch.stack([c * vx - s * vy, s * vx + c * vy], dim=1)
        self.yaw_rad = torch.remainder(self.yaw_rad + self.vel_b[:, 2] * self.dt_s + torch.pi, 2 * torch.pi) - torch.pi
        return torch.zeros(self.num_worlds, dtype=torch.bool, device=self.device)

    def footprint_w(self) -> torch.Tensor:
        """World xy of the footprint points (N, P, 2)."""
        c, s = torch.cos(self.yaw_rad)[:, None], torch.sin(self.yaw_rad)[:, None]
        fx, fy = self._footprint[None, :, 0], self._footprint[None, :, 1]
        return self.pos_xy_w[:, None, :] + torch.stack([c * fx - s * fy, s * fx + c * fy], dim=-1)
