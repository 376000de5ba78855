"""The exported estimator on ONNX Runtime, one 50 Hz tick at a time (numpy only; used by the pipeline)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnxruntime as ort

from reasan.artifacts import ESTIMATOR_STEP_FILE, KIND_FILES, onnx_session, session_metadata
from reasan.deploy.history import SensorHistory
from reasan.deploy.model_check import check_family
from reasan.deploy.policy import all_finite
from reasan.errors import ReasanError
from reasan.interface import (
    ESTIMATOR_STATE_FRAME_AXIS, ESTIMATOR_STATE_INPUTS, ESTIMATOR_STATE_OUTPUTS, ESTIMATOR_STEP_INPUTS,
    ESTIMATOR_STEP_OUTPUTS, GRID_ELEVATION_BINS, GRID_RANGE_M, GRID_SHAPE, HISTORY_FRAMES, IMU_DIM, NUM_RAYS,
)

ESTIMATOR_FILE = KIND_FILES["estimator"][0]


def estimator_onnx(folder: Path) -> Path:
    """The estimator graph the pipeline runs from an exported folder: the one-tick graph where the folder has
    one (it encodes one frame per tick), else the full-history graph (exports before the one-tick graph)."""
    folder = Path(folder)
    step = folder / ESTIMATOR_STEP_FILE
    return step if step.is_file() else folder / ESTIMATOR_FILE


def run_step(session: ort.InferenceSession, grid: np.ndarray, imu: np.ndarray,
             state: list[np.ndarray]) -> tuple[np.ndarray, list[np.ndarray]]:
    """One tick of the step graph: grid (1, 30, 180) normalised, imu (1, 6), the state tensors in
    reasan.interface order -> rays (1, 180) and the next state."""
    feeds = {"grid": grid, "imu": imu, **dict(zip(ESTIMATOR_STATE_INPUTS, state))}
    rays, *state = session.run(list(ESTIMATOR_STEP_OUTPUTS), feeds)
    return rays, state


def episode_start_state(session: ort.InferenceSession, imu: np.ndarray) -> list[np.ndarray]:
    """The step graph's state at an episode start (reasan.interface.ESTIMATOR_STEP_INPUTS): the padding frame's
    encodings, from a run on a zero grid and the first IMU reading ``imu`` (1, 6), repeated over the history."""
    shapes = {i.name: i.shape for i in session.get_inputs()}
    zeros = [np.zeros(shapes[name], np.float32) for name in ESTIMATOR_STATE_INPUTS]
    _, state = run_step(session, np.zeros((1, GRID_ELEVATION_BINS, NUM_RAYS), np.float32), imu, zeros)
    axis = ESTIMATOR_STATE_FRAME_AXIS
    return [np.repeat(np.take(x, [-1], axis=axis), HISTORY_FRAMES - 1, axis=axis) for x in state]


class OnnxEstimator:
    """ONNX estimator, either graph of reasan.interface: the full-history one (grid (1, 15, 30, 180) normalised
    /3 and imu (1, 15, 6) = (gravity, gyro rad/s), oldest first, from a SensorHistory) or the one-tick one
    (this tick's grid and imu, plus the frame encodings it returned last tick). Either gives the rays
    (1, 180) of the same history: after reset, grids zero-padded and the IMU padded with the first frame,
    as in its training data."""

    def __init__(self, path: Path, num_threads: int):
        self.path = path
        self.session = onnx_session(path, num_threads)
        self.metadata = session_metadata(self.session)
        check_family(self.metadata.get("family"), "estimator", path, "the pipeline's estimator slot")
        inputs = {i.name: i.shape for i in self.session.get_inputs()}
        outputs = {o.name: o.shape for o in self.session.get_outputs()}
        self.streaming = set(inputs) == set(ESTIMATOR_STEP_INPUTS)
        frames = [] if self.streaming else [HISTORY_FRAMES]
        want_in = {"grid": [1, *frames, *GRID_SHAPE], "imu": [1, *frames, IMU_DIM]}
        want_out = {"rays": [1, NUM_RAYS]}
        if self.streaming:  # lidar (1, 180, 14, C) azimuth first, motion (1, 14, C)
            for name, out, lead in zip(ESTIMATOR_STATE_INPUTS, ESTIMATOR_STATE_OUTPUTS, ([1, NUM_RAYS], [1])):
                state = inputs[name]
                if len(state) != len(lead) + 2 or not isinstance(state[-1], int):
                    raise ReasanError(f"estimator {str(path)!r}: state input {name!r} is {state}; it needs a static shape "
                                      f"{[*lead, HISTORY_FRAMES - 1, 'channels']}; re-export it")
                want_in[name] = want_out[out] = [*lead, HISTORY_FRAMES - 1, state[-1]]
        for kind, got_all, want_all in (("input", inputs, want_in), ("output", outputs, want_out)):
            for name, shape in want_all.items():
                got = got_all.get(name)
                if got is None or len(got) != len(shape) or any(isinstance(d, int) and d != n for d, n in zip(got, shape)):
                    raise ReasanError(f"estimator {str(path)!r}: {kind} {name!r} is {got}; expected {shape} "
                                      f"({kind}s: {list(got_all)}); re-export it with reasan-train estimator --export")
        if self.metadata.get("history_order", "oldest_first") != "oldest_first":
            raise ReasanError(f"estimator {str(path)!r} expects its history {self.metadata['history_order']}; "
                              f"the pipeline feeds it oldest first")
        self.grid_scale_m = float(self.metadata.get("grid_scale_m", GRID_RANGE_M))
        self.state: list[np.ndarray] | None = None
        self.history = None if self.streaming else SensorHistory(1, self.grid_scale_m)

    def reset(self) -> None:
        if self.streaming:
            self.state = None  # the next tick starts the history from its own IMU reading
        else:
            self.history.reset()

    def __call__(self, grid_m: np.ndarray, gravity: np.ndarray, gyro: np.ndarray) -> np.ndarray:
        imu = np.concatenate([gravity, gyro])[None]
        if self.streaming:
            if self.state is None:
                self.state = episode_start_state(self.session, imu)
            rays, self.state = run_step(self.session, grid_m[None] / self.grid_scale_m, imu, self.state)
        else:
            self.history.push(grid_m[None], imu)
            (rays,) = self.session.run(["rays"], {"grid": self.history.grid, "imu": self.history.imu})
        rays = rays.reshape(-1)
        if not all_finite(rays):
            raise ReasanError("the estimator produced non-finite rays; check the LiDAR grid and the model")
        return rays
