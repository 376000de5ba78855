"""Distillation of an expert into a ray actor with rsl-rl's Distillation (DAgger): the safety expert into the
shield, the map expert into the nav policy; and the checkpoint conversions that let PPO fine-tune a distilled
student and distillation start from a PPO actor.

The student is the task's actor unchanged (ray CNN + LSTM + MLP, reasan.policies.ray_model), so a distilled
checkpoint exports, deploys and trains upper modules like any PPO one. Checkpoints keep reasan's one format: the
student's weights are saved as ``actor_state_dict``, with ``infos["algorithm"]`` naming what trained them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from reasan.errors import ReasanError
from reasan.experts import guidance, predictive, safety
from reasan.experts.guidance import GuidanceExpertCfg
from reasan.experts.predictive import PredictiveExpertCfg
from reasan.experts.safety import SafetyExpertCfg
from reasan.experts.teacher import CLEAN_RAYS_GROUP, EXPERT_GROUP
from reasan.policies.agent import ACTOR_OBS_GROUPS, RayAgentCfg

EXPERTS = {"safety": "reasan.experts.teacher:SafetyExpertModel",
           "ray-cbf": "reasan.experts.teacher:RayCbfExpertModel",
           "predictive": "reasan.experts.teacher:PredictiveExpertModel",
           "ray-predictive": "reasan.experts.teacher:RayPredictiveExpertModel",
           "guidance": "reasan.experts.nav_expert:GuidanceExpertModel"}
"""Expert names (agent.expert_name) -> rsl-rl teacher classes. "safety" and "predictive" are privileged
(ground-truth obstacles); "ray-cbf" and "ray-predictive" are the same filters over the student's own rays, without
their noise. The barrier filters read agent.expert (SafetyExpertCfg), the predictive ones agent.predictive."""
EXPERT_GROUPS = {"safety": [EXPERT_GROUP], "ray-cbf": ["proprio", CLEAN_RAYS_GROUP], "predictive": [EXPERT_GROUP],
                 "ray-predictive": ["proprio", CLEAN_RAYS_GROUP], "guidance": [EXPERT_GROUP]}
"""Expert names -> the observation groups their teacher reads."""
EXPERT_CHECKS = {"safety": safety.check_cfg, "ray-cbf": safety.check_cfg, "predictive": predictive.check_cfg,
                 "ray-predictive": predictive.check_cfg, "guidance": guidance.check_cfg}
"""Expert names -> the check of their config (one-line errors)."""
PREDICTIVE_EXPERTS = ("predictive", "ray-predictive")
DISTILLATION, PPO = "distillation", "ppo"


@dataclass
class DistillationCfg:
    """rsl-rl Distillation settings."""

    num_learning_epochs: int = 1
    gradient_length: int = 12
    """Steps of truncated back-propagation through the student's LSTM (divides num_steps_per_env)."""
    learning_rate: float = 1e-3
    max_grad_norm: float = 1.0
    loss_type: str = "mse"


@dataclass
class DistillAgentCfg(RayAgentCfg):
    """A ray agent (same actor, so checkpoints interchange with PPO's) trained by imitation of an expert; a
    subclass names the expert and adds its config as the field ``expert``."""

    max_iterations: int = 2000
    save_interval: int = 50
    expert_name: str = ""
    distillation: DistillationCfg = field(default_factory=DistillationCfg)
    expert_drives_iterations: int = 10
    """DAgger warm-up: the expert's commands drive the robots for this many iterations, then the student's."""
    student_std: float = 0.05
    """Action noise of the student while it drives (its distribution is not trained by imitation)."""
    action_loss_weights: tuple[float, ...] = ()
    """Per-action weights of the imitation loss (rsl-rl's mse or huber of each action, weighted, then averaged);
    empty: rsl-rl's unweighted loss. An action of wide range dominates an unweighted loss: the map expert's yaw rate
    spans +-3 rad/s against about 1 m/s of speed, and its errors then take most of the gradient."""

    def to_rsl_rl(self) -> dict:
        check_distill_cfg(self)
        base = super().to_rsl_rl()
        student = dict(base["actor"], distribution_cfg=dict(base["actor"]["distribution_cfg"], init_std=self.student_std))
        return {
            "num_steps_per_env": self.num_steps_per_env, "save_interval": self.save_interval,
            "obs_groups": {"student": list(ACTOR_OBS_GROUPS), "teacher": EXPERT_GROUPS[self.expert_name]},
            "student": student, "teacher": {"class_name": EXPERTS[self.expert_name], **vars(self.teacher_cfg())},
            "algorithm": {"class_name": "rsl_rl.algorithms.Distillation", **vars(self.distillation)},
            "logger": "tensorboard", "check_for_nan": True,
        }


    def teacher_cfg(self):
        """The config of the expert that teaches (``expert`` unless a subclass has several)."""
        return self.expert


@dataclass
class ShieldDistillAgentCfg(DistillAgentCfg):
    """The shield's agent imitating a safety expert: a barrier filter (``expert``) or a predictive one
    (``predictive``), by expert_name."""

    expert_name: str = "safety"
    expert: SafetyExpertCfg = field(default_factory=SafetyExpertCfg)
    predictive: PredictiveExpertCfg = field(default_factory=PredictiveExpertCfg)

    def teacher_cfg(self):
        return self.predictive if self.expert_name in PREDICTIVE_EXPERTS else self.expert


@dataclass
class NavDistillAgentCfg(DistillAgentCfg):
    """The nav agent imitating the map expert (reasan.experts.guidance)."""

    max_iterations: int = 3000
    expert_name: str = "guidance"
    expert: GuidanceExpertCfg = field(default_factory=GuidanceExpertCfg)


def distill_agent_cfg_type(agent_cfg: dict) -> type[DistillAgentCfg]:
    """The config class of a saved distillation agent config (by its expert)."""
    return NavDistillAgentCfg if agent_cfg.get("expert_name") == "guidance" else ShieldDistillAgentCfg


def check_distill_cfg(cfg: DistillAgentCfg) -> None:
    """One-line ReasanError for an unknown expert or settings the distillation cannot run with."""
    if cfg.expert_name not in EXPERTS:
        raise ReasanError(f"unknown expert {cfg.expert_name!r} (agent.expert_name); valid: {', '.join(EXPERTS)}")
    EXPERT_CHECKS[cfg.expert_name](cfg.teacher_cfg())
    if cfg.distillation.gradient_length < 1 or cfg.num_steps_per_env % cfg.distillation.gradient_length:
        raise ReasanError(f"agent.distillation.gradient_length={cfg.distillation.gradient_length} must divide "
                          f"agent.num_steps_per_env={cfg.num_steps_per_env}")
    if any(not w >= 0.0 for w in cfg.action_loss_weights) or (cfg.action_loss_weights and not sum(cfg.action_loss_weights) > 0):
        raise ReasanError(f"agent.action_loss_weights={tuple(cfg.action_loss_weights)} must be non-negative with a "
                          f"positive sum (or empty: unweighted)")
    if not cfg.distillation.learning_rate > 0.0:
        raise ReasanError(f"agent.distillation.learning_rate must be positive, got {cfg.distillation.learning_rate}")


def weight_actions(alg, weights: tuple[float, ...], num_actions: int) -> None:
    """Replace the Distillation's loss by its per-action weighted mean (``DistillAgentCfg.action_loss_weights``);
    the weights are normalised to mean 1, so that equal weights give rsl-rl's own loss."""
    if not weights:
        return
    if len(weights) != num_actions:
        raise ReasanError(f"agent.action_loss_weights has {len(weights)} weights; the student has {num_actions} "
                          f"actions: give one weight per action")
    base = alg.loss_fn
    w = torch.tensor(weights, dtype=torch.float32, device=alg.device)
    w = w / w.mean()

    def loss(actions: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        return (base(actions, target, reduction="none") * w.to(actions.dtype)).mean()

    alg.loss_fn = loss


def is_distillation(alg) -> bool:
    from rsl_rl.algorithms import Distillation

    return isinstance(alg, Distillation)


def to_checkpoint(saved: dict) -> dict:
    """rsl-rl's Distillation.save() in reasan's checkpoint format (the student as the actor; no teacher: the expert
    has no weights). PPO's dict passes unchanged."""
    if "student_state_dict" not in saved:
        return saved
    out = {k: v for k, v in saved.items() if k not in ("student_state_dict", "teacher_state_dict")}
    out["actor_state_dict"] = saved["student_state_dict"]
    return out


def load_into(alg, ckpt: dict) -> str:
    """Load a reasan checkpoint into a PPO or Distillation algorithm, across the two; returns a note for the log
    ("" when the checkpoint is the algorithm's own)."""
    trained_by = ckpt["infos"].get("algorithm", PPO)
    own = trained_by == (DISTILLATION if is_distillation(alg) else PPO)
    with_optimizer = own and "optimizer_state_dict" in ckpt
    if is_distillation(alg):
        alg._raw_student.load_state_dict(ckpt["actor_state_dict"], strict=True)
        alg.teacher_loaded = True
        if with_optimizer:
            alg.optimizer.load_state_dict(ckpt["optimizer_state_dict"])
            for group in alg.optimizer.param_groups:  # the saved state holds the old rate; the run's config rules
                group["lr"] = alg.learning_rate
        return "" if own else "the student starts from the PPO checkpoint's actor"
    if own:
        alg.load(ckpt, dict(alg.get_default_load_cfg(), optimizer=with_optimizer), strict=True)
        return ""
    alg.load(ckpt, {"actor": True, "critic": False, "optimizer": False}, strict=True)
    return "the actor is the distilled student; the critic starts from fresh weights (see agent.critic_warmup_iterations)"
