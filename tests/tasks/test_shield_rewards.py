"""Shield reward terms as pure functions, with hand-computed values."""

import math

import torch

from reasan.tasks import rewards as R

DIRS = torch.tensor([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])


def test_time_to_collision_static_dynamic_and_receding():
    dist = torch.tensor([[2.0, 1.0, 3.0, 0.5]])
    dynamic = torch.tensor([[False, True, False, False]])
    obst_vel = torch.tensor([[[0.0, 0.0], [0.0, -1.0], [5.0, 5.0], [0.0, 0.0]]])
    vel = torch.tensor([[1.0, 0.0]])
    ttc = R.time_to_collision(dist, dynamic, obst_vel, DIRS, vel, max_s=3.0)
    # ahead: 2 m at 1 m/s; left: an obstacle coming at 1 m/s from 1 m; behind/right: not closing -> 3 s
    assert torch.allclose(ttc, torch.tensor([[2.0, 1.0, 3.0, 3.0]]), atol=1e-4)
    # a static hit ignores whatever velocity the ray carries
    assert float(R.time_to_collision(dist, ~dynamic & False, obst_vel, DIRS, vel)[0, 1]) == 3.0


def test_ttc_along_picks_the_aligned_ray():
    ttc = torch.tensor([[0.5, 1.0, 2.0, 3.0]])
    assert float(R.ttc_along(ttc, DIRS, torch.tensor([[0.0, 0.7]]))) == 1.0


def test_command_limits_is_a_squared_hinge():
    value = R.command_limits(torch.tensor([[3.0, -1.0, -4.0]]), torch.tensor([2.5, 1.5, 3.0]))
    assert float(value) == 0.25 + 0.0 + 1.0


def test_over_reaction_terms():
    safe = torch.tensor([3.0, 3.0, 1.0])
    cmd = torch.tensor([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]])
    vel = torch.tensor([[-0.5, 0.0], [0.5, 0.0], [-0.5, 0.0]])
    assert R.bad_vel_move(safe, cmd, vel).tolist() == [1.0, 0.0, 0.0]
    still = R.bad_vel_still(torch.tensor([3.0, 1.0]), torch.zeros(2, 2), torch.tensor([[0.3, 0.0], [0.3, 0.0]]))
    assert still.tolist() == [1.0, 0.0]


def test_heuristic_velocity_pushes_away_from_near_rays():
    dist = torch.tensor([[0.5, 3.0, 3.0, 3.0]])  # something 0.5 m ahead
    v = R.heuristic_avoidance_velocity(torch.tensor([[1.0, 0.0]]), dist, DIRS, influence_m=1.0, gain_m_s=1.5)
    assert torch.allclose(v, torch.tensor([[1.0 - 1.5 * 0.5, 0.0]]))  # half-way into the influence zone
    assert math.isclose(float(R.action_smoothness_l2(torch.ones(1, 3), torch.zeros(1, 3), torch.ones(1, 3))), 12.0)
