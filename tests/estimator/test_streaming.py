"""The one-tick estimator: with its frame encodings carried as a state it gives the full network's rays on the
same 15-frame histories, from an episode start and after a reset, for every variant."""

import numpy as np
import pytest
import torch

from reasan.deploy.history import SensorHistory
from reasan.errors import ReasanError
from reasan.estimator.model import ESTIMATORS, RayEstimator, build_estimator
from reasan.estimator.streaming import STATE_SHAPE, StreamingEstimator


def trained_like(variant: str) -> torch.nn.Module:
    """A network whose BatchNorm statistics are not the identity, in eval mode."""
    torch.manual_seed(0)
    model = build_estimator(variant)
    with torch.no_grad():
        model(torch.rand(4, 15, 30, 180), torch.randn(4, 15, 6))
    return model.eval()


def episode_start(step: StreamingEstimator, imu: torch.Tensor) -> torch.Tensor:
    """The padding frame's encoding (a zero grid, the first IMU reading) repeated over the history."""
    _, frames = step(torch.zeros(imu.shape[0], 30, 180), imu, torch.zeros(imu.shape[0], *STATE_SHAPE))
    return frames[:, :, -1:].expand(-1, -1, STATE_SHAPE[1], -1).clone()


@pytest.mark.parametrize("variant", sorted(ESTIMATORS))
def test_step_matches_the_full_network_over_episodes(variant):
    model = trained_like(variant)
    step = StreamingEstimator(model)
    rng = np.random.default_rng(1)
    history = SensorHistory(2)
    worst = 0.0
    with torch.no_grad():
        for tick in range(22):
            if tick == 17:  # a new episode for both rows
                history.reset()
            grid_m = rng.uniform(0, 3, (2, 30, 180)).astype(np.float32)
            imu = torch.from_numpy(rng.standard_normal((2, 6)).astype(np.float32))
            history.push(grid_m, imu.numpy())
            full = model(torch.from_numpy(history.grid), torch.from_numpy(history.imu))
            if tick in (0, 17):
                state = episode_start(step, imu)
            rays, state = step(torch.from_numpy(grid_m / 3.0), imu, state)
            assert rays.shape == (2, 180) and state.shape == (2, *STATE_SHAPE)
            worst = max(worst, float((full - rays).abs().max()))
    assert worst <= 1e-5


def test_patches_must_divide_the_rays():
    with pytest.raises(ReasanError, match="azimuth_patch=7 does not divide the 180 rays"):
        RayEstimator(azimuth_patch=7)
    assert RayEstimator(d_model=16, ff_dim=16, unet_width=8, azimuth_patch=4)(
        torch.rand(1, 15, 30, 180), torch.randn(1, 15, 6)).shape == (1, 180)
