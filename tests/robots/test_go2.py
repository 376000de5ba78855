"""Go2 constants and the name-based joint/actuator mapping against the MJCF."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from reasan.robots.go2 import go2


@pytest.fixture(scope="module")
def model():
    return go2.load_model()


def test_joint_names_order_is_hips_thighs_calves_by_leg():
    expected = [f"{leg}_{part}_joint" for part in ("hip", "thigh", "calf") for leg in ("FL", "FR", "RL", "RR")]
    assert list(go2.JOINT_NAMES) == expected
    assert go2.JOINT_NAMES[:4] == ("FL_hip_joint", "FR_hip_joint", "RL_hip_joint", "RR_hip_joint")
    assert go2.JOINT_NAMES[8] == "FL_calf_joint"
    assert go2.NUM_JOINTS == 12


def test_qpos_indices_map_policy_index_to_named_joint(model):
    idx = go2.joint_qpos_indices(model)
    assert idx.shape == (12,)
    assert len(set(idx.tolist())) == 12
    qposadr_to_joint = {int(model.jnt_qposadr[j]): j for j in range(model.njnt)}
    for i, adr in enumerate(idx):
        joint = qposadr_to_joint[int(adr)]
        assert model.joint(joint).name == go2.JOINT_NAMES[i]
        assert model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_HINGE
    # the free joint takes qpos 0..6, so no policy joint may point there
    assert idx.min() >= 7


def test_dof_indices_map_policy_index_to_named_joint(model):
    idx = go2.joint_dof_indices(model)
    assert len(set(idx.tolist())) == 12
    for i, adr in enumerate(idx):
        joint = int(model.dof_jntid[int(adr)])
        assert model.joint(joint).name == go2.JOINT_NAMES[i]
    assert idx.min() >= 6


def test_actuator_indices_drive_the_named_joint(model):
    idx = go2.actuator_indices(model)
    assert sorted(idx.tolist()) == list(range(model.nu))
    for i, act in enumerate(idx):
        assert model.actuator_trntype[act] == mujoco.mjtTrn.mjTRN_JOINT
        joint = int(model.actuator_trnid[act, 0])
        assert model.joint(joint).name == go2.JOINT_NAMES[i]


def test_action_scales_hips_half():
    scales = go2.action_scales()
    assert scales.shape == (12,)
    np.testing.assert_allclose(scales[:4], 0.125)
    np.testing.assert_allclose(scales[4:], 0.25)


def test_default_pose_gains_and_timing():
    q0 = go2.DEFAULT_JOINT_POS_RAD
    np.testing.assert_allclose(q0[:4], [0.1, -0.1, 0.1, -0.1])  # left hips +, right hips -
    np.testing.assert_allclose(q0[4:8], [0.8, 0.8, 1.0, 1.0])
    np.testing.assert_allclose(q0[8:], -1.5)
    assert go2.KP_NOMINAL == 35.0 and go2.KD_NOMINAL == 0.5
    assert go2.TORQUE_LIMIT_NM == 23.5 and go2.VELOCITY_LIMIT_RAD_S == 30.0
    assert go2.POLICY_DT_S == pytest.approx(0.02)
    assert go2.ACTION_SMOOTHING == 0.8


def test_physics_timestep_matches_constants(model):
    assert model.opt.timestep == pytest.approx(go2.PHYSICS_DT_S)


def test_default_pose_inside_soft_limits(model):
    soft = go2.soft_joint_limits_rad(model)
    hard = go2.joint_limits_rad(model)
    q0 = go2.DEFAULT_JOINT_POS_RAD
    assert np.all(q0 > soft[:, 0]) and np.all(q0 < soft[:, 1])
    # soft range is 90 % of the hard range, same centre
    np.testing.assert_allclose(soft[:, 1] - soft[:, 0], 0.9 * (hard[:, 1] - hard[:, 0]))
    np.testing.assert_allclose(soft.mean(axis=1), hard.mean(axis=1))


def test_unitree_motor_index_follows_sdk_order():
    sdk_legs = ("FR", "FL", "RR", "RL")
    parts = ("hip", "thigh", "calf")
    for i, name in enumerate(go2.JOINT_NAMES):
        leg, part, _ = name.split("_")
        assert go2.UNITREE_MOTOR_INDEX[i] == 3 * sdk_legs.index(leg) + parts.index(part)
    assert sorted(go2.UNITREE_MOTOR_INDEX) == list(range(12))


def test_contact_bodies_match_mjcf_sensors(model):
    from reasan.sim.batched import contact_sensor_layout

    names, _ = contact_sensor_layout(model)
    assert names == go2.CONTACT_BODIES
    assert set(go2.FOOT_BODIES).isdisjoint(go2.UNDESIRED_CONTACT_BODIES)
    assert "base" in go2.UNDESIRED_CONTACT_BODIES
