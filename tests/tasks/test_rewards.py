"""Every reward term in reasan.tasks.rewards against a hand-computed case."""

from __future__ import annotations

import math

import torch
from torch.testing import assert_close

from reasan.tasks import rewards as R

T = torch.tensor


def test_lin_vel_z_l2():
    assert_close(R.lin_vel_z_l2(T([[1.0, 2.0, 3.0], [0.0, 0.0, -0.5]])), T([9.0, 0.25]))


def test_ang_vel_xy_l2():
    assert_close(R.ang_vel_xy_l2(T([[1.0, 2.0, 3.0], [-0.5, 0.0, 10.0]])), T([5.0, 0.25]))


def test_flat_orientation_l2():
    assert_close(R.flat_orientation_l2(T([[0.0, 0.0, -1.0], [0.6, 0.0, -0.8], [0.3, -0.4, -0.866]])),
                 T([0.0, 0.36, 0.25]))


def test_joint_torques_l2():
    assert_close(R.joint_torques_l2(T([[1.0, -2.0, 3.0], [0.0, 0.0, 0.0]])), T([14.0, 0.0]))


def test_power_uses_absolute_values():
    tau = T([[1.0, -2.0, 3.0]])
    qd = T([[-4.0, -1.0, 0.5]])
    assert_close(R.power(tau, qd), T([4.0 + 2.0 + 1.5]))


def test_action_rate_l2():
    assert_close(R.action_rate_l2(T([[1.0, 0.0, -1.0]]), T([[0.0, 0.5, 1.0]])), T([1.0 + 0.25 + 4.0]))


def test_joint_pos_limits_sums_violations_both_sides():
    soft = T([[-1.0, 1.0], [0.0, 2.0], [-2.0, -1.0]])
    q = T([[1.5, -0.25, -1.5],   # above by 0.5, below by 0.25, inside
           [0.0, 1.0, -1.5],     # inside
           [-1.2, 2.5, -0.5]])   # below 0.2, above 0.5, above 0.5
    assert_close(R.joint_pos_limits(q, soft), T([0.75, 0.0, 1.2]))


def test_joint_vel_limits_positive_side_only():
    qd = T([[35.0, -50.0, 29.0], [-100.0, -31.0, 0.0], [31.0, 32.0, 30.0]])
    assert_close(R.joint_vel_limits(qd, 30.0), T([5.0, 0.0, 3.0]))


def test_track_lin_vel_xy_exp():
    cmd = T([[1.0, 0.5, 2.0], [0.0, 0.0, 0.0]])
    vel = T([[0.5, 0.5, -3.0], [0.0, 0.0, 9.0]])  # z ignored
    assert_close(R.track_lin_vel_xy_exp(cmd, vel, 4.0), T([math.exp(-4.0 * 0.25), 1.0]))


def test_track_ang_vel_z_exp():
    cmd = T([[1.0, 0.5, 2.0]])
    ang = T([[5.0, 5.0, 1.5]])  # only w_z matters
    assert_close(R.track_ang_vel_z_exp(cmd, ang, 4.0), T([math.exp(-4.0 * 0.25)]))


def test_joint_deviation_l2():
    q0 = T([0.1, 0.8, -1.5])
    assert_close(R.joint_deviation_l2(T([[0.1, 0.8, -1.5], [0.3, 0.5, -1.5]]), q0), T([0.0, 0.04 + 0.09]))


def test_trot_diagonal_logic():
    # FL, FR, RL, RR
    contacts = T([
        [1, 0, 0, 1],  # FL+RR diagonal -> 1
        [0, 1, 1, 0],  # FR+RL diagonal -> 1
        [1, 1, 0, 0],  # front pair -> 0
        [1, 0, 1, 0],  # left pair (pace) -> 0
        [1, 1, 1, 1],  # all -> 0
        [0, 0, 0, 0],  # flight -> 0
        [1, 0, 0, 0],  # single foot -> 0
        [1, 1, 0, 1],  # diagonal plus one -> 0
        [1, 0, 0, 1],  # diagonal but command too small -> 0
    ]).bool()
    cmd = T([[1.0, 0.0, 0.0]] * 8 + [[0.05, 0.0, 0.05]])
    assert_close(R.trot(contacts, cmd, 0.1), T([1.0, 1.0, 0, 0, 0, 0, 0, 0, 0]))
    # the command norm includes w_z: turning on the spot counts as moving
    assert_close(R.trot(T([[0, 1, 1, 0]]).bool(), T([[0.0, 0.0, 0.5]]), 0.1), T([1.0]))


def test_stand_still():
    contacts = T([[1, 1, 1, 1], [1, 1, 1, 0], [0, 0, 0, 0], [1, 0, 1, 0]]).bool()
    cmd = T([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    # all feet down & still -> 0; still with a foot up -> 1; flight & still -> 1; moving -> 0
    assert_close(R.stand_still(contacts, cmd, 0.2), T([0.0, 1.0, 1.0, 0.0]))


def test_feet_slip():
    foot_vel = torch.zeros(2, 4, 3)
    foot_vel[:, 0] = T([1.0, 2.0, 5.0])   # xy speed^2 = 5 (z ignored)
    foot_vel[:, 1] = T([0.5, 0.0, 0.0])   # 0.25
    foot_vel[:, 3] = T([3.0, 0.0, 0.0])   # 9, but not in contact
    contact = T([[1, 1, 0, 0], [1, 1, 0, 0]]).bool()
    moving = T([True, False])
    assert_close(R.feet_slip(foot_vel, contact, moving), T([5.25, 0.0]))


def test_feet_clearance():
    foot_pos = torch.zeros(1, 4, 3)
    foot_pos[0, :, 2] = T([0.15, 0.05, 0.25, 0.0])
    foot_vel = torch.zeros(1, 4, 3)
    foot_vel[0, 0] = T([4.0, 0.0, 1.0])   # at target -> 0
    foot_vel[0, 1] = T([0.0, 4.0, 0.0])   # |0.05-0.15| * sqrt(4) = 0.2
    foot_vel[0, 2] = T([0.6, 0.8, 0.0])   # |0.25-0.15| * sqrt(1) = 0.1
    # foot 3 not moving -> 0 whatever its height
    assert_close(R.feet_clearance(foot_pos, foot_vel, 0.15), T([0.3]))


def test_feet_height_max_over_touchdowns():
    peak = T([[0.075, 0.30, 0.15, 0.0], [0.075, 0.30, 0.15, 0.0], [0.075, 0.0, 0.0, 0.0]])
    first = T([[1, 0, 1, 0], [1, 1, 1, 0], [1, 0, 0, 0]]).bool()
    moving = T([True, True, False])
    # row 0: touchdown feet 0 (0.5-1)^2=0.25 and 2 (0): max 0.25; row 1: foot 1 (2-1)^2=1; row 2 not moving
    assert_close(R.feet_height(peak, first, 0.15, moving), T([0.25, 1.0, 0.0]))


def test_feet_air_time():
    last_air = T([[0.3, 0.1, 0.5, 0.2], [0.3, 0.1, 0.5, 0.2], [0.3, 0.1, 0.5, 0.2]])
    first = T([[1, 1, 0, 0], [0, 0, 1, 1], [1, 1, 1, 1]]).bool()
    moving = T([True, True, False])
    # row 0: (0.3-0.15) + (0.1-0.15) = 0.1; row 1: 0.35 + 0.05 = 0.4; row 2: not moving
    assert_close(R.feet_air_time(last_air, first, 0.15, moving), T([0.1, 0.4, 0.0]))


def test_every_term_returns_shape_n():
    n = 5
    g = torch.Generator().manual_seed(0)
    v3 = torch.randn(n, 3, generator=g)
    j = torch.randn(n, 12, generator=g)
    feet = torch.randn(n, 4, 3, generator=g)
    contact = torch.rand(n, 4, generator=g) > 0.5
    moving = torch.ones(n, dtype=torch.bool)
    outs = [
        R.lin_vel_z_l2(v3), R.ang_vel_xy_l2(v3), R.flat_orientation_l2(v3), R.joint_torques_l2(j), R.power(j, j),
        R.action_rate_l2(j, j), R.joint_pos_limits(j, torch.tensor([[-1.0, 1.0]] * 12)), R.joint_vel_limits(j, 0.5),
        R.track_lin_vel_xy_exp(v3, v3, 4.0), R.track_ang_vel_z_exp(v3, v3, 4.0), R.joint_deviation_l2(j, j[0]),
        R.trot(contact, v3, 0.1), R.stand_still(contact, v3, 0.2), R.feet_slip(feet, contact, moving),
        R.feet_clearance(feet, feet, 0.15), R.feet_height(contact.float(), contact, 0.15, moving),
        R.feet_air_time(contact.float(), contact, 0.15, moving),
    ]
    for out in outs:
        assert out.shape == (n,)
        assert torch.isfinite(out).all()
