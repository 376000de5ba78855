"""The barrier filter over the rays alone (reasan.experts.ray_cbf): hand-built fans."""

import math

import pytest
import torch

from reasan.errors import ReasanError
from reasan.experts.ray_cbf import RayCbfCfg, RayCbfShield, sector_hits
from reasan.experts.safety import SafetyExpertCfg
from reasan.interface import NUM_RAYS, RAY_CLIP_M
from reasan.raycast.fan import fan_angles_rad


def fan_with_wall_at(distance_m: float, heading_rad: float, width_rad: float = 0.3) -> torch.Tensor:
    """(1, 180) normalised rays: a flat patch at ``distance_m`` around ``heading_rad``, the rest at the clip."""
    angles = fan_angles_rad()
    off = torch.remainder(angles - heading_rad + math.pi, 2 * math.pi) - math.pi
    rays = torch.full((NUM_RAYS,), RAY_CLIP_M)
    near = off.abs() < width_rad
    rays[near] = distance_m / torch.cos(off[near])
    return (rays / RAY_CLIP_M)[None]


def corridor_fan(half_width_m: float, ahead_m: float = math.inf) -> torch.Tensor:
    """(1, 180) normalised rays between two walls at +-half_width_m along x, with a wall across it ahead_m ahead."""
    angles = fan_angles_rad()
    side = half_width_m / angles.sin().abs().clamp(min=1e-6)
    front = torch.where(angles.cos() > 1e-6, ahead_m / angles.cos().clamp(min=1e-6), torch.full_like(angles, math.inf))
    return (torch.minimum(torch.minimum(side, front), torch.tensor(RAY_CLIP_M)) / RAY_CLIP_M)[None]


def proprio(command, previous=(0.0, 0.0, 0.0), yaw_rate_rad_s: float = 0.0):
    return torch.tensor([[0.0, 0.0, 0.25 * yaw_rate_rad_s, 0.0, 0.0, -1.0, *command, *previous]])


def test_sector_hits_find_the_nearest_ray():
    rays = fan_with_wall_at(1.2, 0.0) * RAY_CLIP_M
    nearest, heading, inside = sector_hits(rays, 12)
    k = int(nearest[0].argmin())
    assert nearest[0, k].item() == pytest.approx(1.2, abs=1e-4) and abs(heading[0, k].item()) < 0.02
    assert bool(inside[0, k])


def test_free_fan_passes_the_command():
    cbf = RayCbfShield(1)
    out = cbf.act(proprio((1.0, 0.5, 0.3)), torch.ones(1, NUM_RAYS))
    assert torch.allclose(out, torch.tensor([[1.0, 0.5, 0.3]]), atol=1e-5)


def test_wall_ahead_caps_forward_speed_as_the_expert_does():
    cfg = RayCbfCfg(expert=SafetyExpertCfg(lag_s=1e-3, num_constraints=12), velocities="none")
    out = RayCbfShield(1, cfg).act(proprio((2.0, 0.0, 0.0)), fan_with_wall_at(1.5, 0.0))
    # a static hit 1.5 m ahead: v_x <= 1.5 - 0.35 - 0.15 = 1.0
    assert out[0, 0].item() == pytest.approx(1.0, abs=5e-3)


def test_approaching_hit_is_moving_and_pushes_back():
    cfg = RayCbfCfg(expert=SafetyExpertCfg(lag_s=1e-3, num_constraints=12), velocity_smoothing=1.0)
    cbf = RayCbfShield(1, cfg)
    dt = 0.02
    for k in range(5):  # something closes in from the front at 1 m/s while the robot stands
        out = cbf.act(proprio((0.0, 0.0, 0.0)), fan_with_wall_at(2.0 - k * dt * 1.0, 0.0))
    assert bool(cbf.constraints(fan_with_wall_at(2.0 - 5 * dt, 0.0) * RAY_CLIP_M).dynamic.any())
    assert out[0, 0].item() < -0.2  # it backs away from the moving hit


def test_reset_forgets_the_history():
    cbf = RayCbfShield(2)
    cbf.act(torch.cat([proprio((0.0, 0.0, 0.0))] * 2), torch.cat([fan_with_wall_at(1.0, 0.0)] * 2))
    cbf.reset(torch.tensor([True, False]))
    assert torch.isnan(cbf.previous_points_b[0]).all() and torch.isfinite(cbf.previous_points_b[1]).any()


def test_walls_stay_static_while_the_robot_walks_along_and_towards_them():
    cfg = RayCbfCfg(velocity_smoothing=1.0)
    cbf, out, ahead_m = RayCbfShield(1, cfg), torch.zeros(1, 3), 2.5
    for _ in range(150):  # a 1.6 m corridor, then its end: the ranges change only by the robot's own walk
        ahead_m -= 0.02 * float(cbf.velocity_b[0, 0])
        out = cbf.act(proprio((0.6, 0.0, 0.0), tuple(out[0].tolist())), corridor_fan(0.8, ahead_m))
        assert float(cbf.speed_along_m_s.abs().max()) < cbf.cfg.moving_above_m_s
    assert out[0, 0].item() > 0.3  # it keeps walking the corridor, slower as its end nears


def test_turning_beside_a_wall_does_not_make_it_move():
    cbf = RayCbfShield(1, RayCbfCfg(velocity_smoothing=1.0))
    for k in range(60):  # turning left at 1.5 rad/s: the wall's bearing sweeps clockwise through the sectors
        cbf.act(proprio((0.0, 0.0, 1.5), (0.0, 0.0, 1.5), yaw_rate_rad_s=1.5), fan_with_wall_at(1.0, -1.5 * 0.02 * k))
        assert float(cbf.speed_along_m_s.abs().max()) < cbf.cfg.moving_above_m_s


def test_bad_settings_are_one_line_errors():
    with pytest.raises(ReasanError, match="velocities='radar'"):
        RayCbfShield(1, RayCbfCfg(velocities="radar"))
    with pytest.raises(ReasanError, match="sectors=7 must divide"):
        RayCbfShield(1, RayCbfCfg(sectors=7))
    with pytest.raises(ReasanError, match="alpha=-1.0 must be positive"):
        RayCbfShield(1, RayCbfCfg(expert=SafetyExpertCfg(alpha=-1.0)))
