"""The predictive safety expert (reasan.experts.predictive) and its ray version (reasan.experts.ray_predictive):
hand-built scenes whose answers follow from the geometry."""

import math

import pytest
import torch

from reasan.errors import ReasanError
from reasan.experts.predictive import PredictiveExpertCfg, check_cfg, predicted_clearance, predictive_command, \
    held_candidates, limits_with_yaw, steering_velocities
from reasan.experts.ray_predictive import RayPredictiveCfg, RayPredictiveShield
from reasan.experts.safety import Constraints
from reasan.interface import NUM_RAYS

from test_ray_cbf import corridor_fan, fan_with_wall_at, proprio  # pytest puts tests/experts on sys.path


def obstacles(*items) -> Constraints:
    """Constraints of one world from (distance m, normal towards the robot, velocity m/s, moving, radius m) items."""
    f = lambda i: torch.tensor([[it[i] for it in items]], dtype=torch.float32)  # noqa: E731
    return Constraints(normal_b=f(1), distance_m=f(0), velocity_b=f(2), dynamic=torch.tensor([[it[3] for it in items]]),
                       radius_m=f(4))


FREE = obstacles((math.inf, (1.0, 0.0), (0.0, 0.0), False, 0.0))
CFG = PredictiveExpertCfg(lag_s=0.05, yaw_lag_s=0.05)


def test_free_space_returns_the_command_unchanged():
    command = torch.tensor([[1.2, -0.4, 0.7]])
    out = predictive_command(command, torch.zeros(1, 3), FREE, CFG)
    assert torch.equal(out, command)


def test_a_wall_ahead_slows_the_robot_to_what_stays_clear():
    # a wall 1.2 m ahead: clear for 1.5 s only below (1.2 - 0.35 - 0.1 - comfort 0.3) / 1.5 = 0.3 m/s
    wall = obstacles((1.2, (-1.0, 0.0), (0.0, 0.0), False, 5.0))
    out = predictive_command(torch.tensor([[1.0, 0.0, 0.0]]), torch.zeros(1, 3), wall, CFG)
    assert 0.0 <= out[0, 0].item() <= 0.34 and abs(out[0, 1].item()) < 1e-6


def test_a_corridor_keeps_the_command_along_it():
    walls = obstacles((0.8, (0.0, -1.0), (0.0, 0.0), False, 5.0), (0.8, (0.0, 1.0), (0.0, 0.0), False, 5.0))
    command = torch.tensor([[1.5, 0.0, 0.0]])
    assert torch.equal(predictive_command(command, torch.zeros(1, 3), walls, CFG), command)


def test_a_chaser_from_behind_sends_the_robot_ahead_and_away():
    chaser = obstacles((1.2, (1.0, 0.0), (1.5, 0.0), True, 0.3))
    out = predictive_command(torch.zeros(1, 3), torch.zeros(1, 3), chaser, CFG)
    # standing still it is caught within 0.4 s; the nearest command whose path stays clear runs forward
    assert out[0, 0].item() > 0.5


def test_a_squeeze_with_no_clear_command_takes_the_least_intrusion():
    # chasers closing from both sides along y: nothing keeps the margins, moving along x intrudes least
    squeeze = obstacles((0.9, (0.0, -1.0), (0.0, -1.0), True, 0.3), (0.9, (0.0, 1.0), (0.0, 1.0), True, 0.3))
    out = predictive_command(torch.zeros(1, 3), torch.zeros(1, 3), squeeze, CFG)
    assert abs(out[0, 0].item()) >= 0.99 and abs(out[0, 1].item()) < 0.7


def test_a_dodge_keeps_the_side_of_the_previous_output():
    # a chaser head-on: left and right are equally good, the previous output decides
    chaser = obstacles((1.2, (-1.0, 0.0), (-1.5, 0.0), True, 0.3))
    command = torch.tensor([[1.0, 0.0, 0.0]])
    for side in (1.0, -1.0):
        out = predictive_command(command, torch.zeros(1, 3), chaser, CFG, previous=torch.tensor([[0.0, side, 0.0]]))
        assert out[0, 1].item() * side > 0.5


def test_steering_turns_the_body_only_for_a_chaser():
    n = 1
    limits = limits_with_yaw(FREE, CFG)
    steer = steering_velocities(n, CFG, "cpu")
    _, clearance = predicted_clearance(held_candidates(torch.zeros(1, 3), limits, CFG), steer, limits,
                                       torch.zeros(1, 3), FREE, torch.tensor([0.05]), CFG)
    assert clearance.shape[1] == len(CFG.input_scales) + len(CFG.forward_m_s) * len(CFG.lateral_m_s) + steer.shape[1]
    # a box near on the left: the command bends (or stops) but keeps its yaw rate
    box = obstacles((0.6, (0.0, -1.0), (0.0, 0.0), False, 0.3))
    out = predictive_command(torch.tensor([[0.0, 1.0, 0.4]]), torch.zeros(1, 3), box, CFG)
    assert out[0, 2].item() == pytest.approx(0.4) and out[0, 1].item() < 1.0
    # a chaser closing from the left at 1.5 m/s: the answer may turn; it leaves the chaser's path
    chaser = obstacles((1.0, (0.0, -1.0), (0.0, -1.5), True, 0.3))
    out = predictive_command(torch.zeros(1, 3), torch.zeros(1, 3), chaser, CFG)
    assert out[0, :2].norm().item() > 0.5


def test_bad_settings_are_one_line_errors():
    with pytest.raises(ReasanError, match="horizon_s"):
        check_cfg(PredictiveExpertCfg(horizon_s=0.0))
    with pytest.raises(ReasanError, match="dynamic_margin_m"):
        check_cfg(PredictiveExpertCfg(dynamic_margin_m=-0.1))
    with pytest.raises(ReasanError, match="step_s"):
        check_cfg(PredictiveExpertCfg(step_s=2.0))
    with pytest.raises(ReasanError, match="input_scales"):
        check_cfg(PredictiveExpertCfg(input_scales=(0.5,)))
    with pytest.raises(ReasanError, match="dynamic_margin_m"):
        RayPredictiveShield(1, RayPredictiveCfg(predictive=PredictiveExpertCfg(dynamic_margin_m=0.0)))


def test_ray_version_passes_free_fans_and_slows_for_a_wall():
    shield = RayPredictiveShield(1)
    command = (1.0, 0.5, 0.3)
    assert torch.allclose(shield.act(proprio(command), torch.ones(1, NUM_RAYS)), torch.tensor([command]))
    shield.reset()
    out = shield.act(proprio((2.0, 0.0, 0.0)), fan_with_wall_at(1.2, 0.0, width_rad=1.3))  # a wide wall: no way round
    assert 0.0 < out[0, 0].item() <= 0.7  # slowed to what stays clear over the horizon


def test_ray_version_walks_a_corridor():
    shield = RayPredictiveShield(1)
    out = shield.act(proprio((1.0, 0.0, 0.0)), corridor_fan(0.8))
    assert out[0, 0].item() == pytest.approx(1.0) and abs(out[0, 1].item()) < 1e-6
