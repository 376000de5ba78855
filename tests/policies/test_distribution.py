"""The actors' Gaussian: rsl-rl's, sampled as mean + std x N(0, 1) (no torch.normal, whose std check syncs on CUDA)."""

from __future__ import annotations

import pytest
import torch

from reasan.policies.distribution import SyncFreeGaussian
from reasan.tasks.registry import get_task


def test_samples_have_the_distributions_mean_and_std_without_torch_normal(monkeypatch):
    dist = SyncFreeGaussian(3, init_std=0.5)
    mean = torch.tensor([1.0, -2.0, 0.0]).expand(20000, 3)
    dist.update(mean)

    def refuse(*args, **kwargs):
        raise AssertionError("torch.normal reads std back to the host")

    monkeypatch.setattr(torch, "normal", refuse)
    torch.manual_seed(0)
    samples = dist.sample()
    assert samples.shape == (20000, 3)
    torch.testing.assert_close(samples.mean(0), mean[0], atol=0.02, rtol=0)
    torch.testing.assert_close(samples.std(0), torch.full((3,), 0.5), atol=0.02, rtol=0)
    assert torch.allclose(dist.log_prob(samples), torch.distributions.Normal(mean, 0.5).log_prob(samples).sum(-1))


@pytest.mark.parametrize("task", ["loco", "shield", "nav-distill"])
def test_every_agent_builds_its_actor_with_it(task):
    cfg = get_task(task).agent_cfg().to_rsl_rl()
    actor = cfg.get("actor") or cfg["student"]
    assert actor["distribution_cfg"]["class_name"] == "reasan.policies.distribution:SyncFreeGaussian"
