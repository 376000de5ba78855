"""PPO agent configs for rsl-rl-lib: recurrent actor-critic (LSTM 256 + MLP 512-256-128, ELU); the ray
variant (shield, navigation) adds circular-CNN encoders for the ray groups (paper Sec. III)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class RecurrentModelCfg:
    rnn_type: str = "lstm"
    rnn_hidden_dim: int = 256
    rnn_num_layers: int = 1
    hidden_dims: tuple[int, ...] = (512, 256, 128)
    activation: str = "elu"
    init_std: float = 1.0
    """Initial action std of the actor's Gaussian (scalar, learnable)."""


@dataclass
class PpoCfg:
    num_learning_epochs: int = 5
    """rsl-rl's default and half the update cost of the authors' release (10); docs/performance.md."""
    num_mini_batches: int = 4
    clip_param: float = 0.2
    gamma: float = 0.99
    lam: float = 0.95
    value_loss_coef: float = 1.0
    entropy_coef: float = 0.005
    learning_rate: float = 1e-3
    max_grad_norm: float = 1.0
    use_clipped_value_loss: bool = True
    schedule: str = "adaptive"
    desired_kl: float = 0.01
    use_mixed_precision: bool = False
    """bf16 autocast for the update's forward passes (rsl-rl's option)."""


@dataclass
class AgentCfg:
    num_steps_per_env: int = 24
    max_iterations: int = 5000
    save_interval: int = 50
    tf32: bool = True
    """On CUDA, let matmuls and cuDNN use TF32 (10-bit mantissa inputs, fp32 accumulation): the PPO update
    runs several times faster and the policy-gradient noise dwarfs the rounding."""
    critic_warmup_iterations: int = 0
    """PPO from an actor trained otherwise (a distilled student): the actor stays frozen at its learning rate for
    this many iterations while the fresh critic learns its values."""
    sync_free_batches: bool = True
    """Recurrent PPO mini-batches from reasan.train.storage, laid out once per update, rather than rsl-rl's
    generator, which re-derives the layout in every mini-batch with host syncs; the batches are the same, and their
    masks carry the rows the models (reasan.policies.recurrent) unpad by."""
    fused_adam: bool = True
    """On CUDA, PPO's Adam runs as one fused kernel over all parameters, its step counters on the device (rsl-rl's
    default Adam reads each parameter's counter on the host at every step); the same update rule."""
    sync_free_update: bool = True
    """PPO's update as reasan.train.ppo.SyncFreePPO: the adaptive learning rate and the losses stay on the device,
    so that (with sync_free_batches, whose masks let the models unpad without a sync) the host never waits for the
    device between mini-batches on CUDA; rsl-rl's update rule, batches and schedule."""
    random_episode_starts: bool = True
    """When a trainer is built (fresh or resumed), each env's episode clock starts at a random step of its episode
    (``BatchedEnv.spread_episode_starts``), so that the first iterations' batches span every phase of an episode."""
    model: RecurrentModelCfg = field(default_factory=RecurrentModelCfg)
    ppo: PpoCfg = field(default_factory=PpoCfg)

    def to_rsl_rl(self) -> dict:
        """The train_cfg dict that rsl-rl's OnPolicyRunner expects."""
        m = self.model
        model = {
            "class_name": "reasan.policies.recurrent:TrajectoryRNNModel",
            "hidden_dims": list(m.hidden_dims), "activation": m.activation, "obs_normalization": False,
            "rnn_type": m.rnn_type, "rnn_hidden_dim": m.rnn_hidden_dim, "rnn_num_layers": m.rnn_num_layers,
        }
        actor = dict(model, distribution_cfg={
            "class_name": "reasan.policies.distribution:SyncFreeGaussian", "init_std": m.init_std, "std_type": "scalar",
        })
        algorithm = {"class_name": "reasan.train.ppo:SyncFreePPO" if self.sync_free_update else "rsl_rl.algorithms.PPO",
                     **vars(self.ppo)}
        return {
            "num_steps_per_env": self.num_steps_per_env, "save_interval": self.save_interval,
            "obs_groups": {"actor": ["actor"], "critic": ["critic"]},
            "actor": actor, "critic": dict(model), "algorithm": algorithm, "logger": "tensorboard",
            "check_for_nan": True,
        }


@dataclass
class RayEncoderCfg:
    """CircularRayEncoder arguments (reasan.policies.ray_model)."""

    conv_channels: tuple[int, ...] = (4, 8, 16)
    kernels: tuple[int, ...] = (5, 3, 3)
    pools: tuple[int, ...] = (2, 2, 3)
    mlp_dims: tuple[int, ...] = (256, 256)
    out_dim: int = 64


ACTOR_OBS_GROUPS = ("proprio", "rays")
CRITIC_OBS_GROUPS = ("proprio", "priv", "critic_rays")


@dataclass
class RayAgentCfg(AgentCfg):
    """Shield / navigation agent: the actor sees (proprio, rays), the critic (proprio, priv, critic_rays)."""

    save_interval: int = 100
    actor_rays: RayEncoderCfg = field(default_factory=RayEncoderCfg)
    critic_rays: RayEncoderCfg = field(default_factory=lambda: RayEncoderCfg(
        conv_channels=(8, 16, 32), mlp_dims=(512, 512), out_dim=128))
    ppo: PpoCfg = field(default_factory=lambda: PpoCfg(num_mini_batches=8, entropy_coef=0.01, desired_kl=0.005))

    def to_rsl_rl(self) -> dict:
        cfg = super().to_rsl_rl()
        ray_model = "reasan.policies.ray_model:RayRNNModel"
        cfg["actor"] |= {"class_name": ray_model, "ray_groups": ["rays"], "ray_encoder": vars(self.actor_rays)}
        cfg["critic"] |= {"class_name": ray_model, "ray_groups": ["critic_rays"], "ray_encoder": vars(self.critic_rays)}
        cfg["obs_groups"] = {"actor": list(ACTOR_OBS_GROUPS), "critic": list(CRITIC_OBS_GROUPS)}
        return cfg


def agent_cfg_type(agent_cfg: dict) -> type[AgentCfg]:
    """The config class a checkpoint's saved agent_cfg dict belongs to."""
    if "distillation" in agent_cfg:
        from reasan.experts.distill import distill_agent_cfg_type

        return distill_agent_cfg_type(agent_cfg)
    return RayAgentCfg if "actor_rays" in agent_cfg else AgentCfg
