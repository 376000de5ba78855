"""What an exported policy carries about itself: the robot, the observation layout and its provenance.

Shield and navigation policies also carry the fingerprints (sha256, task, iteration) of the lower modules
they were trained against, so that a deployment can tell when it pairs them with other weights.
"""

from __future__ import annotations

from reasan.artifacts import module_fingerprint
from reasan.errors import ReasanError
from reasan.interface import (
    LOCO_COMMAND_LIMITS, LOCO_COMMAND_SCALE, LOCO_OBS_LAYOUT, NUM_RAYS, PROPRIO_LAYOUTS, RAY_CLIP_M,
    RAY_FIRST_ANGLE_DEG, RAY_STEP_DEG,
)
from reasan.robots.go2 import go2

LOWER_MODULE_KEYS = {"shield": ("loco_model",), "nav": ("shield_model", "loco_model")}
"""env_cfg keys naming the frozen lower modules of each ray family."""


def loco_metadata(infos: dict | None = None) -> dict:
    """Robot and I/O facts a deployment of the loco policy needs (everything in policy joint order)."""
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
        "obs_layout": [{"name": name, "size": size, "scale": scale} for name, size, scale in LOCO_OBS_LAYOUT],
        "command_scale": list(LOCO_COMMAND_SCALE),
        "unitree_motor_index": list(go2.UNITREE_MOTOR_INDEX),
    }


def ray_layout() -> dict:
    """The 180-ray fan both ray policies (and the estimator's output) use."""
    return {
        "num_rays": NUM_RAYS,
        "first_angle_deg": RAY_FIRST_ANGLE_DEG,
        "step_deg": RAY_STEP_DEG,
        "angle_of_ray_k_deg": "-180 + 2k",
        "direction": "counter-clockwise seen from above (k=0 backward, 45 right, 90 forward, 135 left)",
        "frame": "yaw-only base frame, horizontal, from the base origin",
        "clip_m": RAY_CLIP_M,
        "normalization_m": RAY_CLIP_M,
        "normalized": True,
    }


def velocity_command_output() -> dict:
    return {
        "names": ["v_x", "v_y", "w_z"],
        "units": ["m/s", "m/s", "rad/s"],
        "meaning": "velocity command in the base frame, raw (unclipped); the loco policy receives it clamped",
        "loco_command_limits": list(LOCO_COMMAND_LIMITS),
    }


def _ray_family_metadata(family: str, infos: dict | None) -> dict:
    layout = PROPRIO_LAYOUTS[family]
    size = sum(s for _, s, _ in layout)
    if infos is not None:
        dims = infos["obs_dims"]
        if dims.get("proprio") != size or dims.get("rays") != NUM_RAYS:
            raise ReasanError(f"{family} checkpoint has proprio {dims.get('proprio')} / rays {dims.get('rays')} "
                              f"observations; the {family} interface is proprio {size} / rays {NUM_RAYS}")
    env_cfg = (infos or {}).get("env_cfg") or {}
    lower = {}
    for key in LOWER_MODULE_KEYS[family]:
        path = env_cfg.get(key)
        lower[key.removesuffix("_model")] = module_fingerprint(path) if path else {"path": None, "sha256": None}
    return {
        "policy_dt_s": go2.POLICY_DT_S,
        "input_dims": {"proprio_obs": size, "ray_obs": NUM_RAYS},
        "proprio_layout": [{"name": name, "size": s, "scale": scale} for name, s, scale in layout],
        "ray_layout": ray_layout(),
        "output": velocity_command_output(),
        "lower_modules": lower,
    }


def shield_metadata(infos: dict | None = None) -> dict:
    """I/O of the safety shield: (proprio 12, rays 180) -> safe velocity command; its frozen loco."""
    return _ray_family_metadata("shield", infos)


def nav_metadata(infos: dict | None = None) -> dict:
    """I/O of the navigation policy: (proprio 11, rays 180) -> velocity command; its shield and loco."""
    return _ray_family_metadata("nav", infos)


ROBOT_METADATA = {"loco": loco_metadata, "shield": shield_metadata, "nav": nav_metadata}
"""Per task family: the robot/I-O block written into the ONNX metadata; each takes the checkpoint infos."""
