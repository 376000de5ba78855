"""The estimator's input history, the one implementation the deployed pipeline and the evaluation share."""

from __future__ import annotations

import numpy as np

from reasan.interface import GRID_RANGE_M, GRID_SHAPE, HISTORY_FRAMES, IMU_DIM


class SensorHistory:
    """The last HISTORY_FRAMES LiDAR grids and IMU readings of ``num_worlds`` robots, oldest first, as the
    estimator was trained on them: grids normalised by ``grid_scale_m`` and zero before the episode's first
    frame, the IMU padded with the episode's first reading. ``grid`` (N, 15, 30, 180), ``imu`` (N, 15, 6)."""

    def __init__(self, num_worlds: int, grid_scale_m: float = GRID_RANGE_M):
        self.grid_scale_m = float(grid_scale_m)
        self.grid = np.zeros((num_worlds, HISTORY_FRAMES, *GRID_SHAPE), np.float32)
        self.imu = np.zeros((num_worlds, HISTORY_FRAMES, IMU_DIM), np.float32)
        self.empty = True

    def reset(self) -> None:
        """Start a new episode for every world."""
        self.grid[:] = 0.0
        self.imu[:] = 0.0
        self.empty = True

    def push(self, grid_m: np.ndarray, imu: np.ndarray) -> None:
        """Append one frame: grid_m (N, 30, 180) metres, imu (N, 6) = projected gravity + angular velocity."""
        self.grid[:, :-1] = self.grid[:, 1:]
        self.grid[:, -1] = grid_m / self.grid_scale_m
        if self.empty:
            self.imu[:] = imu[:, None]
            self.empty = False
        else:
            self.imu[:, :-1] = self.imu[:, 1:]
            self.imu[:, -1] = imu
