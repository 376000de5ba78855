"""rsl-rl's PPO with an update that never waits for the device between mini-batches.

rsl-rl's ``PPO.update`` compares each mini-batch's KL divergence with the target in Python to adapt the learning rate,
and reads each loss back with ``.item()``: on CUDA, five host syncs per mini-batch, each of which drains the device
queue before the host may launch the next kernels. Here the adaptive rate is a 0-d device tensor that the fused Adam
reads directly, and the losses are summed on the device; the host reads both once, when the update ends. The update
rule, the batches and the schedule are rsl-rl's (tests/train/test_ppo.py trains both side by side)."""

from __future__ import annotations

import torch
from rsl_rl.algorithms import PPO
from torch import nn

from reasan.errors import ReasanError


class SyncFreePPO(PPO):
    """rsl-rl's PPO without its RND and symmetry extensions, which reasan does not use."""

    def __init__(self, *args, rnd_cfg: dict | None = None, symmetry_cfg: dict | None = None, **kwargs):
        if rnd_cfg or symmetry_cfg:
            raise ReasanError("SyncFreePPO has no RND or symmetry extension; use rsl_rl.algorithms.PPO for those")
        super().__init__(*args, **kwargs)

    def _adapted_rate(self, lr: torch.Tensor, kl_mean: torch.Tensor) -> torch.Tensor:
        """rsl-rl's adaptive schedule as device arithmetic: /1.5 above twice the target KL, x1.5 below half of it."""
        lower = torch.clamp(lr / 1.5, min=1e-5)
        higher = torch.clamp(lr * 1.5, max=1e-2)
        raise_it = (kl_mean < self.desired_kl / 2.0) & (kl_mean > 0.0)
        return torch.where(kl_mean > self.desired_kl * 2.0, lower, torch.where(raise_it, higher, lr))

    def _set_rate(self, lr: torch.Tensor | float) -> None:
        for group in self.optimizer.param_groups:
            group["lr"] = lr

    def update(self) -> tuple[dict[str, float], dict[str, float]]:
        adaptive = self.desired_kl is not None and self.schedule == "adaptive"
        # a fused (or capturable) Adam reads a tensor rate on the device; any other optimiser gets a float per step
        tensor_rate = all(group.get("fused") or group.get("capturable") for group in self.optimizer.param_groups)
        lr = torch.tensor(self.learning_rate, dtype=torch.float32, device=self.device)
        sums = torch.zeros(3, device=self.device)  # value, surrogate, entropy
        num_updates = 0
        if self.actor.is_recurrent or self.critic.is_recurrent:
            generator = self.storage.recurrent_mini_batch_generator(self.num_mini_batches, self.num_learning_epochs)
        else:
            generator = self.storage.mini_batch_generator(self.num_mini_batches, self.num_learning_epochs)
        for batch in generator:
            if self.normalize_advantage_per_mini_batch and batch.advantages.numel() > 1:
                with torch.no_grad():
                    batch.advantages = (batch.advantages - batch.advantages.mean()) / (batch.advantages.std() + 1e-8)
            with torch.amp.autocast(device_type=torch.device(self.device).type, enabled=self.use_mixed_precision,
                                    dtype=torch.bfloat16):
                self.actor(batch.observations, masks=batch.masks, hidden_state=batch.hidden_states[0],
                           stochastic_output=True)
                actions_log_prob = self.actor.get_output_log_prob(batch.actions)
                values = self.critic(batch.observations, masks=batch.masks, hidden_state=batch.hidden_states[1])
                distribution_params = self.actor.output_distribution_params
                entropy = self.actor.output_entropy
                if adaptive:
                    with torch.no_grad():
                        kl_mean = torch.mean(self.actor.get_kl_divergence(batch.old_distribution_params,
                                                                          distribution_params))
                        if self.is_multi_gpu:
                            torch.distributed.all_reduce(kl_mean, op=torch.distributed.ReduceOp.SUM)
                            kl_mean /= self.gpu_world_size
                        # every rank sees the same reduced KL, so every rank computes the same rate
                        lr = self._adapted_rate(lr, kl_mean)
                    self._set_rate(lr if tensor_rate else float(lr))
                ratio = torch.exp(actions_log_prob - batch.old_actions_log_prob.squeeze(-1))
                advantages = batch.advantages.squeeze(-1)
                surrogate_loss = torch.max(-advantages * ratio, -advantages * torch.clamp(
                    ratio, 1.0 - self.clip_param, 1.0 + self.clip_param)).mean()
                if self.use_clipped_value_loss:
                    value_clipped = batch.values + (values - batch.values).clamp(-self.clip_param, self.clip_param)
                    value_loss = torch.max((values - batch.returns).pow(2),
                                           (value_clipped - batch.returns).pow(2)).mean()
                else:
                    value_loss = (batch.returns - values).pow(2).mean()
                entropy_loss = -entropy.mean()
                loss = surrogate_loss + self.value_loss_coef * value_loss + self.entropy_coef * entropy_loss
            self.optimizer.zero_grad()
            loss.backward()
            if self.is_multi_gpu:
                self.reduce_parameters()
            nn.utils.clip_grad_norm_(self.actor.parameters(), self.max_grad_norm)
            nn.utils.clip_grad_norm_(self.critic.parameters(), self.max_grad_norm)
            self.optimizer.step()
            sums += torch.stack([value_loss, surrogate_loss, entropy_loss]).detach().float()
            num_updates += 1
        obs = self.storage.observations.flatten(0, 1)
        self.actor.update_normalization(obs)
        self.critic.update_normalization(obs)
        self.learning_rate = float(lr)  # the iteration's one read of the rate, with the losses below
        self._set_rate(self.learning_rate)  # checkpoints and other code see a float, as with rsl-rl's PPO
        mean_value, mean_surrogate, mean_entropy = (sums / max(num_updates, 1)).tolist()
        stats = {"Optimizer/learning_rate": self.learning_rate,
                 "Model/mean_policy_std": self.actor.output_std.mean().item()}
        self.storage.clear()
        return {"value": mean_value, "surrogate": mean_surrogate, "entropy": mean_entropy}, stats
