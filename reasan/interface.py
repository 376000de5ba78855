"""The I/O contract between the modules, the simulator side and the robot side (no torch, no mujoco).

Every number here has this one home; tasks, policies, the ray casters, the estimator and the deployed
runtime import it. Layouts are ``(name, size, scale)`` tuples in observation order; a scaled term is
``raw * scale``.
"""

from __future__ import annotations

METADATA_KEY = "reasan"
"""Key of the JSON metadata entry in every exported model's ONNX metadata_props."""

# -- locomotion -------------------------------------------------------------------------------------
LOCO_OBS_LAYOUT = (
    ("base_ang_vel_b", 3, 0.25),
    ("projected_gravity", 3, 1.0),
    ("command_lin_vel_xy", 2, 2.0),
    ("command_ang_vel_z", 1, 0.25),
    ("joint_pos_minus_default", 12, 1.0),
    ("joint_vel", 12, 0.05),
    ("last_action", 12, 1.0),
)
"""Loco actor observation (45) in the release's order."""
LOCO_OBS_DIM = sum(size for _, size, _ in LOCO_OBS_LAYOUT)
LOCO_NUM_ACTIONS = 12
LOCO_COMMAND_SCALE = (2.0, 2.0, 0.25)
"""Scales of (v_x, v_y, w_z) in the loco observation; upper modules feed commands through them."""
LOCO_COMMAND_LIMITS = (2.5, 1.5, 3.0)
"""|v_x| m/s, |v_y| m/s, |w_z| rad/s accepted from an upper module (the release's clamp)."""
LOCO_MIN_LIN_VEL_X_M_S = -1.0
"""The loco is trained to back up at most this fast (reasan.tasks.loco_cfg.CommandCfg): faster backward
commands are clamped to it in front of the loco, since past about -1.7 m/s its front thighs strike the ground."""
LOCO_COMMAND_LOW = (LOCO_MIN_LIN_VEL_X_M_S, -LOCO_COMMAND_LIMITS[1], -LOCO_COMMAND_LIMITS[2])
LOCO_COMMAND_HIGH = LOCO_COMMAND_LIMITS
"""The box (v_x, v_y, w_z) a command is clamped into in front of the loco."""

# -- rays ---------------------------------------------------------------------------------------------
NUM_RAYS = 180
"""Horizontal rays of the fan (and of the estimator's output): ray k points at -180 + 2k degrees."""
RAY_FIRST_ANGLE_DEG = -180.0
RAY_STEP_DEG = 360.0 / NUM_RAYS
RAY_CLIP_M = 3.0
"""Policy rays: distance clipped to 3 m, divided by 3 (1.0 = 3 m or nothing closer)."""

# -- shield and navigation ------------------------------------------------------------------------------
SHIELD_PROPRIO_LAYOUT = (
    ("base_ang_vel_b", 3, 0.25),
    ("projected_gravity", 3, 1.0),
    ("input_velocity_command", 3, 1.0),
    ("last_action", 3, 1.0),
)
"""Shield actor 'proprio' group (12): gyro, gravity, the command to make safe (v_x, v_y, w_z raw),
the shield's own previous raw output."""
NAV_PROPRIO_LAYOUT = (
    ("base_ang_vel_b", 3, 0.25),
    ("projected_gravity", 3, 1.0),
    ("goal_pos_xy_yaw_frame", 2, 1.0),
    ("last_action", 3, 1.0),
)
"""Navigation actor 'proprio' group (11): gyro, gravity, goal (x, y) in the yaw-only base frame (m,
unclipped), the nav policy's own previous raw output."""
PROPRIO_LAYOUTS = {"shield": SHIELD_PROPRIO_LAYOUT, "nav": NAV_PROPRIO_LAYOUT}
COMMAND_DIM = 3
"""Shield and nav outputs: a (v_x, v_y, w_z) velocity command, raw."""

# -- recurrent policies -----------------------------------------------------------------------------------
STATE_INPUTS = ("h_in", "c_in")
STATE_OUTPUTS = ("h_out", "c_out")
"""LSTM state tensors of every exported policy, shape (num_layers, batch, hidden)."""

# -- exteroceptive estimator ------------------------------------------------------------------------------
HISTORY_FRAMES = 15
"""Frames of LiDAR grid and IMU the estimator sees, oldest first."""
GRID_ELEVATION_BINS = 30
GRID_AZIMUTH_BINS = NUM_RAYS
GRID_SHAPE = (GRID_ELEVATION_BINS, GRID_AZIMUTH_BINS)
"""LiDAR grid per frame: 30 elevation bins (-5..55 deg, 2 deg) x 180 azimuth bins; cells hold metres."""
GRID_ELEVATION_RANGE_DEG = (-5.0, 55.0)
GRID_RANGE_M = 3.0
"""Grid cells and the estimator's rays are clipped to this range and divided by it (empty cells = 1)."""
IMU_DIM = 6
IMU_LAYOUT = ("projected_gravity",) * 3 + ("ang_vel_rad_s",) * 3
ESTIMATOR_INPUTS = ("grid", "imu")
ESTIMATOR_OUTPUTS = ("rays",)
"""The full-history graph: grid (1, 15, 30, 180) / GRID_RANGE_M and imu (1, 15, 6), oldest first -> rays (1, 180)."""
ESTIMATOR_STATE_INPUTS = ("lidar_in", "motion_in")
ESTIMATOR_STATE_OUTPUTS = ("lidar_out", "motion_out")
ESTIMATOR_STEP_INPUTS = ("grid", "imu", *ESTIMATOR_STATE_INPUTS)
ESTIMATOR_STEP_OUTPUTS = ("rays", *ESTIMATOR_STATE_OUTPUTS)
"""The one-tick graph: this tick's grid (1, 30, 180) / GRID_RANGE_M and imu (1, 6), plus the state the previous
tick returned (the last 14 frames' encodings: ``lidar`` (1, 180, 14, channels), azimuth first, and ``motion``
(1, 14, channels); shapes as the graph's inputs) -> rays (1, 180) and the next state. The state tensors are
ESTIMATOR_STATE_INPUTS and ESTIMATOR_STATE_OUTPUTS, paired in order. An episode starts from the padding
frame's encodings, the newest entries of the state outputs after a run on a zero grid and the first IMU reading
(from a zero state), repeated along ESTIMATOR_STATE_FRAME_AXIS."""
ESTIMATOR_STATE_FRAME_AXIS = -2
"""Axis of the frames (oldest first) in each of the one-tick graph's state tensors."""
