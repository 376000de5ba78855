"""PD torque, DC-motor clipping, action smoothing and joint targets against their formulas."""

from __future__ import annotations

import torch

from reasan.robots.go2 import go2
from reasan.sim.actuator import dc_motor_clip, joint_targets, pd_torque, smooth_action

L, V = 23.5, 30.0


def test_pd_torque_formula_hand_computed():
    q_t = torch.tensor([[1.0, 0.0, -0.5]])
    q = torch.tensor([[0.5, 0.2, -0.5]])
    qd = torch.tensor([[2.0, -4.0, 10.0]])
    kp = torch.tensor([[35.0, 35.0, 20.0]])
    kd = torch.tensor([[0.5, 0.5, 1.0]])
    strength = torch.tensor([[1.0, 0.9, 1.1]])
    tau = pd_torque(q_t, q, qd, kp, kd, strength)
    # 1.0*(35*0.5 - 0.5*2) = 16.5 ; 0.9*(35*-0.2 + 0.5*4) = 0.9*(-5) = -4.5 ; 1.1*(0 - 10) = -11
    torch.testing.assert_close(tau, torch.tensor([[16.5, -4.5, -11.0]]))


def test_pd_torque_matches_general_formula_random():
    g = torch.Generator().manual_seed(0)
    args = [torch.randn(5, 12, generator=g) for _ in range(3)]
    kp, kd, s = (torch.rand(5, 12, generator=g) + 0.5 for _ in range(3))
    expected = s * (kp * (args[0] - args[1]) - kd * args[2])
    torch.testing.assert_close(pd_torque(*args, kp, kd, s), expected)


def test_dc_clip_hand_computed_envelope():
    # big positive and negative demands expose the upper and lower envelope
    qd = torch.tensor([0.0, 15.0, -15.0, 90.0, -90.0, 30.0, -30.0, 45.0])
    upper = dc_motor_clip(torch.full_like(qd, 1e3), qd, L, V)
    lower = dc_motor_clip(torch.full_like(qd, -1e3), qd, L, V)
    # upper = min(L*(1 - qd/V), L), qd clamped to +-60 first
    torch.testing.assert_close(upper, torch.tensor([23.5, 11.75, 23.5, -23.5, 23.5, 0.0, 23.5, -11.75]))
    # lower = max(L*(-1 - qd/V), -L)
    torch.testing.assert_close(lower, torch.tensor([-23.5, -23.5, -11.75, -23.5, 23.5, -23.5, 0.0, -23.5]))


def test_dc_clip_passes_torques_inside_envelope():
    qd = torch.tensor([0.0, 15.0, -15.0, 5.0])
    tau = torch.tensor([10.0, 11.0, -11.0, -3.0])
    torch.testing.assert_close(dc_motor_clip(tau, qd, L, V), tau)


def test_dc_clip_matches_formula_random():
    g = torch.Generator().manual_seed(1)
    tau = 60 * torch.randn(64, 12, generator=g)
    qd = 50 * torch.randn(64, 12, generator=g)
    qdc = qd.clamp(-2 * V, 2 * V)
    upper = torch.minimum(L * (1 - qdc / V), torch.tensor(L))
    lower = torch.maximum(L * (-1 - qdc / V), torch.tensor(-L))
    expected = torch.minimum(torch.maximum(tau, lower), upper)
    out = dc_motor_clip(tau, qd, L, V)
    torch.testing.assert_close(out, expected)
    assert out.abs().max() <= L


def test_smooth_action_and_targets():
    a = torch.tensor([[1.0, -1.0, 0.5]])
    a_prev = torch.tensor([[0.0, 1.0, 0.5]])
    a_s = smooth_action(a, a_prev, 0.8)
    torch.testing.assert_close(a_s, torch.tensor([[0.8, -0.6, 0.5]]))
    q0 = torch.tensor([0.1, 0.8, -1.5])
    scales = torch.tensor([0.125, 0.25, 0.25])
    torch.testing.assert_close(joint_targets(a_s, q0, scales), torch.tensor([[0.2, 0.65, -1.375]]))


def test_targets_with_go2_scales_full_vector():
    g = torch.Generator().manual_seed(2)
    a, a_prev = torch.randn(3, 12, generator=g), torch.randn(3, 12, generator=g)
    q0 = torch.tensor(go2.DEFAULT_JOINT_POS_RAD, dtype=torch.float32)
    scales = torch.tensor(go2.action_scales(), dtype=torch.float32)
    q_t = joint_targets(smooth_action(a, a_prev, go2.ACTION_SMOOTHING), q0, scales)
    expected = q0 + scales * (0.8 * a + 0.2 * a_prev)
    torch.testing.assert_close(q_t, expected)
    # hips move half as far as thighs for the same action
    unit = joint_targets(torch.ones(1, 12), q0, scales) - q0
    torch.testing.assert_close(unit[0, :4], torch.full((4,), 0.125))
    torch.testing.assert_close(unit[0, 4:], torch.full((8,), 0.25))
