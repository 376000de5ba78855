"""The privileged safety filter on hand-computed cases (reasan.experts.safety)."""

import math

import pytest
import torch

from reasan.errors import ReasanError
from reasan.experts.safety import (SafetyExpertCfg, check_cfg, footprint_constraints, lag_weight, nearest_feasible,
                                   safe_command)

CYL, BOX, EMPTY = 0, 1, -1
NO_LAG = 1e-3  # a robot that takes its command at once: the plain CBF


def world(obstacles, robot_xy=(0.0, 0.0), robot_yaw=0.0):
    """One world: obstacles as (kind, (x, y), (hx, hy), yaw, (vx, vy), dynamic)."""
    k = max(len(obstacles), 1)
    kind = torch.full((1, k), EMPTY, dtype=torch.int8)
    center, half, vel = torch.zeros(1, k, 2), torch.zeros(1, k, 2), torch.zeros(1, k, 2)
    yaw, dyn = torch.zeros(1, k), torch.zeros(1, k, dtype=torch.bool)
    for i, (kd, c, h, y, v, d) in enumerate(obstacles):
        kind[0, i], center[0, i], half[0, i], yaw[0, i], vel[0, i], dyn[0, i] = kd, torch.tensor(c), torch.tensor(h), y, torch.tensor(v), d
    return footprint_constraints(torch.tensor([robot_xy]), torch.tensor([robot_yaw]), kind, center, half, yaw, vel, dyn, 8)


def run(cons, command, vel_now=(0.0, 0.0, 0.0), lag=NO_LAG, **cfg):
    cfg = SafetyExpertCfg(**cfg)
    return safe_command(torch.tensor([command]), torch.tensor([vel_now]), cons, cfg, lag_s=lag)[0]


def test_free_space_returns_the_command():
    for cmd in ((1.0, 0.3, 0.5), (-0.5, -1.0, -2.0), (0.0, 0.0, 0.0)):
        assert torch.allclose(run(world([]), cmd), torch.tensor(cmd))


def test_obstacle_ahead_caps_forward_speed():
    # cylinder r 0.3 at 1.5 m ahead: h = 1.5 - 0.3 - 0.35 - 0.15 = 0.7, so v_x <= alpha h = 0.7
    out = run(world([(CYL, (1.5, 0.0), (0.3, 0.3), 0.0, (0.0, 0.0), False)]), (2.0, 0.0, 0.0))
    assert out[0].item() == pytest.approx(0.7, abs=2e-3) and abs(out[1].item()) < 1e-5
    # a command within the barrier passes unchanged
    assert torch.allclose(run(world([(CYL, (1.5, 0.0), (0.3, 0.3), 0.0, (0.0, 0.0), False)]), (0.5, 0.2, 0.1)),
                          torch.tensor([0.5, 0.2, 0.1]))


def test_lag_tightens_the_bound_by_the_current_velocity():
    cons = world([(CYL, (1.5, 0.0), (0.3, 0.3), 0.0, (0.0, 0.0), False)])
    beta = float(lag_weight(torch.tensor(0.7), 1.0))
    # n = (-1, 0): -u_x >= (-0.7 + beta * 1.0) / (1 - beta) when already walking at 1 m/s
    out = run(cons, (2.0, 0.0, 0.0), vel_now=(1.0, 0.0, 0.0), lag=0.7)
    assert out[0].item() == pytest.approx((0.7 - beta) / (1.0 - beta), abs=2e-3)


def test_chaser_from_behind_pushes_forward():
    # dynamic cylinder 1.5 m behind at +1 m/s: h = 1.5 - 0.3 - 0.35 - 1.0 = -0.15; u_x >= 1.0 + 0.15
    out = run(world([(CYL, (-1.5, 0.0), (0.3, 0.3), 0.0, (1.0, 0.0), True)]), (0.0, 0.0, 0.0), moving_rule="barrier")
    assert out[0].item() == pytest.approx(1.15, abs=2e-3) and abs(out[1].item()) < 1e-5
    # its escape heading is straight ahead: no turn
    assert abs(out[2].item()) < 1e-5


def test_corridor_clamps_the_lateral_speed_both_ways():
    walls = [(BOX, (0.0, 1.0), (5.0, 0.1), 0.0, (0.0, 0.0), False), (BOX, (0.0, -1.0), (5.0, 0.1), 0.0, (0.0, 0.0), False)]
    # wall faces 0.9 m away: h = 0.9 - 0.5 = 0.4, so |v_y| <= 0.4; v_x is free
    for vy in (1.0, -1.0):
        out = run(world(walls), (1.0, vy, 0.0), turn_gain=0.0)
        assert out[0].item() == pytest.approx(1.0, abs=1e-4) and out[1].item() == pytest.approx(0.4 * vy, abs=2e-3)


def test_rotated_box_and_robot_yaw():
    # a box yawed 90 deg is a wall across x; the robot faces +y (yaw 90 deg) and the wall is 1.5 m to its left
    cons = world([(BOX, (0.0, 0.0), (0.1, 2.0), math.pi / 2, (0.0, 0.0), False)], robot_xy=(0.0, -1.6),
                 robot_yaw=math.pi / 2)
    assert cons.distance_m[0, 0].item() == pytest.approx(1.5, abs=1e-5)
    assert torch.allclose(cons.normal_b[0, 0], torch.tensor([-1.0, 0.0]), atol=1e-5)  # behind the robot's front


def test_infeasible_squeeze_takes_the_least_violation():
    chasers = [(CYL, (-1.0, 0.0), (0.3, 0.3), 0.0, (1.0, 0.0), True), (CYL, (1.0, 0.0), (0.3, 0.3), 0.0, (-1.0, 0.0), True)]
    cfg = SafetyExpertCfg()
    cons = world(chasers)
    from reasan.experts.safety import barrier_halfplanes

    normals, bounds = barrier_halfplanes(cons, torch.zeros(1, 3), torch.tensor([NO_LAG]), cfg)
    u, feasible = nearest_feasible(torch.tensor([[0.3, 0.0]]), normals, bounds)
    assert not bool(feasible[0])
    assert u[0, 0].item() == pytest.approx(0.0, abs=1e-3)  # u_x >= 1.65 and u_x <= -1.65: the middle


def test_walkable_box_limits_free_commands():
    out = run(world([]), (3.0, -2.0, 0.0), max_forward_m_s=2.5, max_lateral_m_s=1.2)
    assert out[0].item() == pytest.approx(2.5, abs=1e-4) and out[1].item() == pytest.approx(-1.2, abs=1e-4)


@pytest.mark.parametrize("field,value", [("alpha", 0.0), ("static_margin_m", -0.1), ("dynamic_margin_m", 0.0)])
def test_bad_values_are_one_line_errors(field, value):
    with pytest.raises(ReasanError, match=f"{field}={value} must be positive"):
        check_cfg(SafetyExpertCfg(**{field: value}))


def test_velocity_obstacle_steps_out_of_a_straight_path():
    # an obstacle 3 m ahead comes straight at the standing robot at 1.5 m/s: the velocity-obstacle rule steps
    # sideways out of its path (the barrier rule would back away along it)
    cons = world([(CYL, (3.0, 0.0), (0.3, 0.3), 0.0, (-1.5, 0.0), True)])
    out = run(cons, (0.0, 0.0, 0.0), turn_gain=0.0, dynamic_margin_m=0.3, moving_rule="velocity_obstacle")
    assert abs(out[1].item()) > 0.3 and abs(out[1].item()) > abs(out[0].item())
    barrier = run(cons, (0.0, 0.0, 0.0), turn_gain=0.0, dynamic_margin_m=0.3, moving_rule="barrier")
    assert abs(barrier[1].item()) < 1e-4
    # one that passes far to the side needs nothing
    far = world([(CYL, (3.0, 2.5), (0.3, 0.3), 0.0, (-1.5, 0.0), True)])
    assert torch.allclose(run(far, (0.5, 0.0, 0.0), dynamic_margin_m=0.3, moving_rule="velocity_obstacle"),
                          torch.tensor([0.5, 0.0, 0.0]), atol=1e-4)


def test_the_walkable_box_narrows_near_obstacles():
    far = run(world([(CYL, (0.0, 5.0), (0.3, 0.3), 0.0, (0.0, 0.0), False)]), (-2.0, -2.0, 0.0), turn_gain=0.0)
    assert far[0].item() == pytest.approx(-1.5, abs=1e-4) and far[1].item() == pytest.approx(-1.3, abs=1e-4)
    # 1.2 m from a footprint (within near_within_m[0]): the near limits, 1.0 m/s back and sideways
    near = run(world([(CYL, (0.0, 1.5), (0.3, 0.3), 0.0, (0.0, 0.0), False)]), (-2.0, -2.0, 0.0), turn_gain=0.0)
    assert near[0].item() == pytest.approx(-1.0, abs=1e-4) and near[1].item() == pytest.approx(-1.0, abs=1e-4)


def test_yaw_follows_the_input_along_walls_and_turns_only_for_chasers():
    wall = world([(BOX, (0.0, 0.9), (5.0, 0.1), 0.0, (0.0, 0.0), False)])
    out = run(wall, (0.5, 1.0, 0.8))  # bent sideways by a static wall: the input's yaw rate stays
    assert out[2].item() == pytest.approx(0.8, abs=1e-5) and out[1].item() < 0.5
    chaser = world([(CYL, (-1.5, 0.3), (0.3, 0.3), 0.0, (1.0, 0.0), True)])
    escaped = run(chaser, (0.0, 0.0, 0.8), moving_rule="barrier")  # bent by a chaser: turn towards the escape
    assert escaped[2].item() != pytest.approx(0.8, abs=1e-3)
