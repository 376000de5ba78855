"""The estimator networks: the paper's size, shapes, input checks, circular azimuth, the variant factory."""

import pytest
import torch

from reasan.errors import ReasanError
from reasan.estimator.model import ESTIMATORS, FrameEncoder, build_estimator, count_parameters


def inputs(batch=2):
    return torch.rand(batch, 15, 30, 180), torch.randn(batch, 15, 6)


def test_main_network_has_the_papers_size():
    assert count_parameters(build_estimator("main")) == 2_139_489  # paper: ~2.14 M


@pytest.mark.parametrize("variant", ["main", "gru", "convgru", "fast", "lite"])
def test_variants_map_a_history_to_180_rays(variant):
    model = build_estimator(variant).eval()
    with torch.inference_mode():
        rays = model(*inputs())
    assert rays.shape == (2, 180) and torch.isfinite(rays).all()


def test_agg_is_the_main_network_and_fast_and_lite_narrow_ones():
    assert type(build_estimator("agg")) is type(build_estimator("main")) is type(build_estimator("fast"))
    assert type(build_estimator("lite")) is type(build_estimator("main"))
    assert set(ESTIMATORS) == {"main", "gru", "convgru", "agg", "fast", "lite"}
    assert count_parameters(build_estimator("fast")) < count_parameters(build_estimator("main")) / 4
    assert len(build_estimator("lite").transformer.layers) == 1
    assert count_parameters(build_estimator("lite")) < count_parameters(build_estimator("fast")) * 2 / 3


def test_unknown_variant_lists_the_valid_ones():
    with pytest.raises(ReasanError, match="unknown estimator variant 'lstm'; valid: main, gru, convgru, agg, fast, lite"):
        build_estimator("lstm")


@pytest.mark.parametrize("grid_shape, imu_shape, expected", [
    ((2, 14, 30, 180), (2, 15, 6), r"grid must be \(B, 15, 30, 180\)"),
    ((2, 15, 180, 30), (2, 15, 6), r"grid must be \(B, 15, 30, 180\)"),
    ((2, 15, 30, 180), (2, 6), r"imu must be \(2, 15, 6\)"),
    ((2, 15, 30, 180), (3, 15, 6), r"imu must be \(2, 15, 6\)"),
])
def test_wrong_shapes_name_the_expected_one(grid_shape, imu_shape, expected):
    model = build_estimator("gru").eval()
    with pytest.raises(ValueError, match=expected):
        model(torch.zeros(grid_shape), torch.zeros(imu_shape))


def test_frame_features_wrap_around_in_azimuth():
    encoder = FrameEncoder().eval()
    grid, imu = inputs()
    with torch.inference_mode():
        a = encoder(grid, imu)
        b = encoder(torch.roll(grid, 7, dims=-1), imu)
    torch.testing.assert_close(torch.roll(a, 7, dims=-1), b)
