"""The conservative loss branch by branch, against numbers worked out by hand (normalised units)."""

import pytest
import torch

from reasan.estimator.loss import conservative_loss, huber_loss


def loss(pred, target):
    return float(conservative_loss(torch.tensor([pred]), torch.tensor([target])))


def test_overestimate_counts_double_and_near_hinge_adds():
    # Huber(0.2) = 0.5 * 0.2^2 = 0.02, doubled = 0.04; near hinge 0.05 * relu(0.2 + 0.1) = 0.015
    assert loss([0.2], [0.0]) == pytest.approx(0.055)


def test_underestimate_of_a_far_target_is_plain_huber():
    assert loss([0.6], [1.0]) == pytest.approx(0.5 * 0.4 ** 2)


def test_huber_is_linear_beyond_beta():
    # |d| = 2.2 > 1: Huber = 2.2 - 0.5 = 1.7, over-estimate: x2
    assert loss([3.0], [0.8]) == pytest.approx(3.4)


def test_near_hinge_is_zero_once_short_by_the_margin():
    # pred 0.1 for target 0.3: 0.2 short > 0.1 margin; only Huber(0.2) = 0.02 remains
    assert loss([0.1], [0.3]) == pytest.approx(0.02)


def test_exact_near_prediction_still_pays_the_margin():
    assert loss([0.3], [0.3]) == pytest.approx(0.05 * 0.1)


def test_target_at_the_threshold_is_not_near():
    assert loss([0.5], [0.5]) == pytest.approx(0.0)


def test_near_term_is_a_mean_over_the_near_elements_only():
    # weighted Huber mean (0.04 + 0.08) / 2 = 0.06; near mean over the one near element: 0.3 -> 0.015
    assert loss([0.2, 0.6], [0.0, 1.0]) == pytest.approx(0.075)


def test_no_near_target_gives_no_nan():
    pred = torch.tensor([[0.9, 1.2]], requires_grad=True)
    value = conservative_loss(pred, torch.tensor([[1.0, 1.0]]))
    value.backward()
    # (Huber(0.1) + 2 Huber(0.2)) / 2 = (0.005 + 0.04) / 2
    assert float(value.detach()) == pytest.approx(0.0225)
    assert torch.isfinite(pred.grad).all()


def test_huber_loss_is_the_plain_mean():
    assert float(huber_loss(torch.tensor([0.2, 3.0]), torch.tensor([0.0, 0.8]))) == pytest.approx((0.02 + 1.7) / 2)
