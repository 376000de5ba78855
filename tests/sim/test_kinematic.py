"""Kinematic fidelity: the fitted response settles where it should, moves the body, and fails clearly."""

import math

import pytest
import torch

from reasan.errors import ReasanError
from reasan.sim.kinematic import KinematicSim, ResponseModel


def response(rate=0.1, noise=0.0):
    grid = [[-2.5, 0.0, 2.5], [-1.5, 0.0, 1.5], [-3.0, 0.0, 3.0]]
    steady = [[-1.0, 0.0, 2.0], [-1.0, 0.0, 1.0], [-1.5, 0.0, 1.5]]
    return ResponseModel(grid, steady, [rate] * 3, [noise] * 3, 0.02)


def test_held_command_settles_at_the_interpolated_steady_state():
    sim = KinematicSim(2, response(), randomize=0.0)
    cmd = torch.tensor([[1.25, 0.0, 0.0], [0.0, -0.75, 3.0]])
    for _ in range(200):
        sim.step(cmd)
    assert torch.allclose(sim.vel_b, torch.tensor([[1.0, 0.0, 0.0], [0.0, -0.5, 1.5]]), atol=1e-3)
    beyond = sim.steady_state(torch.tensor([[9.0, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    assert float(beyond[0, 0]) == pytest.approx(2.0)  # clamped at the loco limit


def test_body_moves_along_its_heading():
    sim = KinematicSim(1, response(rate=1.0), randomize=0.0)
    sim.reset(torch.tensor([0]), torch.zeros(1, 2), torch.tensor([math.pi / 2]))
    for _ in range(50):  # 1 s at the 2 m/s steady state of v_x = 2.5
        sim.step(torch.tensor([[2.5, 0.0, 0.0]]))
    assert torch.allclose(sim.pos_xy_w, torch.tensor([[0.0, 2.0]]), atol=1e-4)
    foot = sim.footprint_w()[0]
    assert float(foot[:, 1].max() - foot[:, 1].min()) == pytest.approx(0.64, abs=1e-5)  # long axis along +y


def test_round_trip_and_missing_file(tmp_path):
    model = response(noise=0.01)
    model.save(tmp_path / "r.json")
    assert ResponseModel.load(tmp_path / "r.json") == model
    with pytest.raises(ReasanError, match="fit-response"):
        ResponseModel.load(tmp_path / "missing.json")
