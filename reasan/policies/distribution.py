"""rsl-rl's Gaussian action distribution, sampled without a host sync."""

from __future__ import annotations

import torch
from rsl_rl.modules.distribution import GaussianDistribution


class SyncFreeGaussian(GaussianDistribution):
    """rsl-rl's GaussianDistribution whose samples are mean + std x N(0, 1).

    torch's ``Normal.sample`` calls ``torch.normal``, which checks std >= 0 by reading a reduction back to the host:
    one host sync per policy step on CUDA (rsl-rl's ``distribution.py:196``, a frequent sync site in
    docs/performance.md). rsl-rl clamps the std positive before it builds the distribution, so the check is moot; the
    samples have the same law, the parameters and the exported graph are rsl-rl's."""

    def sample(self) -> torch.Tensor:
        dist = self._distribution
        return torch.addcmul(dist.loc, dist.scale, torch.randn_like(dist.loc))
