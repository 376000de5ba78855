"""The one-tick estimator: with its frame encodings carried as a state it gives the full network's rays on the
same 15-frame histories, from an episode start and after a reset, for every variant."""

import numpy as np
import pytest
import torch

from reasan.deploy.history import SensorHistory
from reasan.errors import ReasanError
from reasan.estimator.model import ESTIMATORS, RayEstimator, build_estimator
from reasan.estimator.streaming import STATE_SHAPES, StreamingEstimator


def trained_like(variant: str) -> torch.nn.Module:
    """A network whose BatchNorm statistics are not the identity, in eval mode."""
    torch.manual_seed(0)
    model = build_estimator(variant)
    with torch.no_grad():
        model(torch.rand(4, 15, 30, 180), torch.randn(4, 15, 6))
    return model.eval()


def episode_start(step: StreamingEstimator, imu: torch.Tensor) -> list[torch.Tensor]:
    """The padding frame's encodings (a zero grid, the first IMU reading) repeated over the history."""
    zeros = [torch.zeros(imu.shape[0], *shape) for shape in STATE_SHAPES]
    _, *state = step(torch.zeros(imu.shape[0], 30, 180), imu, *zeros)
    return [x[..., -1:, :].repeat_interleave(14, dim=-2) for x in state]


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
            rays, *state = step(torch.from_numpy(grid_m / 3.0), imu, *state)
            assert rays.shape == (2, 180) and [x.shape for x in state] == [(2, *shape) for shape in STATE_SHAPES]
            worst = max(worst, float((full - rays).abs().max()))
    assert worst <= 1e-5


def test_rewritten_tick_gives_the_main_networks_rays():
    """The main network's tick runs on its own weights, rewritten (split token projection, folded temporal
    encoding, 2-D Transformer layers): the rays agree with from_azimuth_major on the same frames."""
    model = trained_like("fast")
    step = StreamingEstimator(model)
    assert step.project is not None
    torch.manual_seed(3)
    lidar, motion = torch.rand(2, 180, 15, 16), torch.randn(2, 15, 16)
    frames = torch.cat([lidar, motion[:, None].expand(-1, 180, -1, -1)], dim=3)  # (B, 180, 15, 32)
    with torch.no_grad():
        assert (step._rays(lidar, motion) - model.from_azimuth_major(frames)).abs().max() <= 1e-5


def test_patches_must_divide_the_rays():
    with pytest.raises(ReasanError, match="azimuth_patch=7 does not divide the 180 rays"):
        RayEstimator(azimuth_patch=7)
    assert RayEstimator(d_model=16, ff_dim=16, unet_width=8, azimuth_patch=4)(
        torch.rand(1, 15, 30, 180), torch.randn(1, 15, 6)).shape == (1, 180)
