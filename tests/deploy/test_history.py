"""The estimator history shared by the pipeline and the evaluation: oldest first, grids zero-padded and
normalised, the IMU padded with the episode's first reading, a fresh start after reset."""

import numpy as np

from reasan.deploy.history import SensorHistory


def test_frames_shift_in_oldest_first_with_the_training_padding():
    h = SensorHistory(2, grid_scale_m=3.0)
    imu0 = np.array([[0.0, 0.0, -1.0, 0.1, 0.2, 0.3]] * 2, np.float32)
    h.push(np.full((2, 30, 180), 1.5, np.float32), imu0)
    assert h.grid.shape == (2, 15, 30, 180) and h.imu.shape == (2, 15, 6)
    assert (h.grid[:, :-1] == 0).all() and np.allclose(h.grid[:, -1], 0.5)
    assert np.allclose(h.imu, imu0[:, None])  # every slot holds the first reading
    h.push(np.full((2, 30, 180), 3.0, np.float32), imu0 + 1.0)
    assert np.allclose(h.grid[:, -2:, 0, 0], [0.5, 1.0]) and np.allclose(h.imu[:, -1], imu0 + 1.0)
    assert np.allclose(h.imu[:, -2], imu0)
    h.reset()
    assert not h.grid.any() and not h.imu.any()
    h.push(np.zeros((2, 30, 180), np.float32), imu0 + 2.0)
    assert np.allclose(h.imu, (imu0 + 2.0)[:, None])
