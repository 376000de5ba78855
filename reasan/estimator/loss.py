"""Training losses of the estimator, in normalised units (1.0 = 3 m).

The conservative loss punishes over-estimating a range (seeing free space that is not there) twice as
much as under-estimating it, and adds a hinge that pushes near ranges (target < 1.5 m) to be predicted
at least 0.1 (0.3 m) short.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

OVERESTIMATE_WEIGHT = 2.0
NEAR_TARGET = 0.5
"""Targets below this (1.5 m) get the near-range hinge."""
NEAR_MARGIN = 0.1
NEAR_WEIGHT = 0.05


def huber_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean smooth-L1 (beta 1) over all elements; pred and target (B, 180). Scalar."""
    return F.smooth_l1_loss(pred, target, beta=1.0)


def conservative_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """mean(w * Huber(pred, target)) with w = 2 where pred > target else 1, plus 0.05 * the mean over the
    elements with target < 0.5 of relu(pred - target + 0.1) (0 when there are none). Scalar."""
    huber = F.smooth_l1_loss(pred, target, beta=1.0, reduction="none")
    weight = torch.where(pred > target, OVERESTIMATE_WEIGHT, 1.0)
    near = (target < NEAR_TARGET).to(pred.dtype)
    hinge = F.relu(pred - target + NEAR_MARGIN) * near
    # sum / count instead of indexing: no host sync and 0 (not NaN) when no target is near
    near_term = hinge.sum() / near.sum().clamp(min=1.0)
    return (weight * huber).mean() + NEAR_WEIGHT * near_term
