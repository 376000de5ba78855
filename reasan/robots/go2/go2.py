"""Unitree Go2: the single source of joint order, default pose, gains and action mapping.

Every module (tasks, export, deployment) imports these names; nothing else hard-codes them.
Numbers follow the REASAN release (see README.md next to this file for sources).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the constants serve the robot-side runtime, which has no mujoco
    import mujoco

MJCF_PATH = Path(__file__).with_name("go2.xml")

# Policy joint order (IsaacLab order of the release): hips, then thighs, then calves; legs FL, FR, RL, RR.
LEGS = ("FL", "FR", "RL", "RR")
JOINT_NAMES = tuple(f"{leg}_{part}_joint" for part in ("hip", "thigh", "calf") for leg in LEGS)
NUM_JOINTS = len(JOINT_NAMES)

DEFAULT_JOINT_POS_RAD = np.array(
    [0.1, -0.1, 0.1, -0.1, 0.8, 0.8, 1.0, 1.0, -1.5, -1.5, -1.5, -1.5], dtype=np.float64
)
"""q0 in policy order: hips +-0.1 (left +), thighs 0.8 front / 1.0 rear, calves -1.5."""

# Unitree SDK motor index of each policy joint (SDK order FR, FL, RR, RL x hip, thigh, calf).
UNITREE_MOTOR_INDEX = (3, 0, 9, 6, 4, 1, 10, 7, 5, 2, 11, 8)

KP_NOMINAL = 35.0
"""Proportional gain, N*m/rad (the release overwrites its cfg's 25 with 35)."""
KD_NOMINAL = 0.5
"""Derivative gain, N*m*s/rad."""
TORQUE_LIMIT_NM = 23.5
"""Stall torque and saturation of the DC-motor curve, all joints."""
VELOCITY_LIMIT_RAD_S = 30.0
"""No-load speed of the DC-motor curve; also the soft joint-velocity limit."""
SOFT_JOINT_POS_LIMIT_FACTOR = 0.9
"""Soft position limits: this fraction of the MJCF range, centred."""

ACTION_SCALE = 0.25
"""q* = q0 + ACTION_SCALE * a_s (rad per unit action)."""
HIP_SCALE_FACTOR = 0.5
"""Hips use ACTION_SCALE * HIP_SCALE_FACTOR."""
ACTION_SMOOTHING = 0.8
"""a_s = ACTION_SMOOTHING * a_t + (1 - ACTION_SMOOTHING) * a_{t-1}."""

PHYSICS_DT_S = 0.005
DECIMATION = 4
POLICY_DT_S = PHYSICS_DT_S * DECIMATION
BASE_INIT_HEIGHT_M = 0.40

BASE_BODY = "base"
FOOT_BODIES = tuple(f"{leg}_foot" for leg in LEGS)
CONTACT_BODIES = (
    "base", "head",
    *(f"{leg}_hip" for leg in LEGS),
    *(f"{leg}_thigh" for leg in LEGS),
    *(f"{leg}_calf" for leg in LEGS),
    *FOOT_BODIES,
)
"""Bodies with a net-contact-force sensor in go2.xml, in sensor order."""
UNDESIRED_CONTACT_BODIES = tuple(b for b in CONTACT_BODIES if b not in FOOT_BODIES)
"""Bodies whose contact counts as a collision for the shield and nav tasks (all but the feet)."""


def action_scales() -> np.ndarray:
    """Per-joint scale from raw action to target offset, rad, shape (12,)."""
    scales = np.full(NUM_JOINTS, ACTION_SCALE)
    scales[:4] *= HIP_SCALE_FACTOR
    return scales


def load_model() -> mujoco.MjModel:
    import mujoco

    return mujoco.MjModel.from_xml_path(str(MJCF_PATH))


def joint_qpos_indices(model: mujoco.MjModel) -> np.ndarray:
    """qpos address of each policy joint, looked up by name, shape (12,)."""
    return np.array([model.jnt_qposadr[model.joint(name).id] for name in JOINT_NAMES])


def joint_dof_indices(model: mujoco.MjModel) -> np.ndarray:
    """qvel address of each policy joint, looked up by name, shape (12,)."""
    return np.array([model.jnt_dofadr[model.joint(name).id] for name in JOINT_NAMES])


def actuator_indices(model: mujoco.MjModel) -> np.ndarray:
    """Actuator driving each policy joint, looked up through its joint, shape (12,)."""
    joint_of_actuator = {int(model.actuator_trnid[i, 0]): i for i in range(model.nu)}
    return np.array([joint_of_actuator[model.joint(name).id] for name in JOINT_NAMES])


def joint_limits_rad(model: mujoco.MjModel) -> np.ndarray:
    """Hard position limits of each policy joint, shape (12, 2)."""
    return np.array([model.jnt_range[model.joint(name).id] for name in JOINT_NAMES])


def soft_joint_limits_rad(model: mujoco.MjModel) -> np.ndarray:
    """Soft limits: SOFT_JOINT_POS_LIMIT_FACTOR of the range about its middle, shape (12, 2)."""
    hard = joint_limits_rad(model)
    mid = hard.mean(axis=1, keepdims=True)
    half = (hard[:, 1:] - hard[:, :1]) / 2 * SOFT_JOINT_POS_LIMIT_FACTOR
    return np.concatenate([mid - half, mid + half], axis=1)
