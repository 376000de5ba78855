"""What an exported policy carries about itself: the robot, the observation layout and its provenance."""

from __future__ import annotations

from reasan.robots.go2 import go2

METADATA_KEY = "reasan"


def loco_metadata() -> dict:
    """Robot and I/O facts a deployment of the loco policy needs (everything in policy joint order)."""
    from reasan.tasks.loco import ACTOR_OBS_LAYOUT, LOCO_COMMAND_SCALE

    return {
        "joint_names": list(go2.JOINT_NAMES),
        "default_joint_pos_rad": go2.DEFAULT_JOINT_POS_RAD.tolist(),
        "kp": go2.KP_NOMINAL,
        "kd": go2.KD_NOMINAL,
        "torque_limit_nm": go2.TORQUE_LIMIT_NM,
        "velocity_limit_rad_s": go2.VELOCITY_LIMIT_RAD_S,
        "action_scale": go2.ACTION_SCALE,
        "hip_scale_factor": go2.HIP_SCALE_FACTOR,
        "action_smoothing": go2.ACTION_SMOOTHING,
        "policy_dt_s": go2.POLICY_DT_S,
        "physics_dt_s": go2.PHYSICS_DT_S,
        "obs_layout": [{"name": name, "size": size, "scale": scale} for name, size, scale in ACTOR_OBS_LAYOUT],
        "command_scale": list(LOCO_COMMAND_SCALE),
        "unitree_motor_index": list(go2.UNITREE_MOTOR_INDEX),
    }


ROBOT_METADATA = {"loco": loco_metadata}
"""Per task family: the robot/I-O block written into the ONNX metadata."""
