"""Task registry: name -> env cfg, agent cfg and env factory; listable from the CLI."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from reasan.errors import ReasanError
from reasan.policies.agent import AgentCfg, RayAgentCfg


@dataclass(frozen=True)
class TaskSpec:
    name: str
    description: str
    family: str
    """Tasks of one family share observation layouts: a checkpoint of one resumes in another."""
    env_cfg: Callable[[], Any]
    agent_cfg: Callable[[], AgentCfg]
    make_env: Callable[[Any], Any]


def _loco_env(cfg):
    from reasan.tasks.loco import LocoEnv

    return LocoEnv(cfg)


def _loco_cfg():
    from reasan.tasks.loco_cfg import LocoEnvCfg

    return LocoEnvCfg()


def _loco_stage2_cfg():
    from reasan.tasks.loco_cfg import loco_stage2_cfg

    return loco_stage2_cfg()


def _loco_rough_env(cfg):
    from reasan.tasks.loco_rough import LocoRoughEnv

    return LocoRoughEnv(cfg)


def _loco_rough_cfg():
    from reasan.tasks.loco_rough import LocoRoughEnvCfg

    return LocoRoughEnvCfg()


def _shield_env(cfg):
    from reasan.tasks.shield import ShieldEnv

    return ShieldEnv(cfg)


def _shield_cfg():
    from reasan.tasks.shield import ShieldEnvCfg

    return ShieldEnvCfg()


def _shield_stage2_cfg():
    from reasan.tasks.shield import shield_stage2_cfg

    return shield_stage2_cfg()


def _shield_distill_cfg():
    from reasan.tasks.shield import shield_stage2_cfg

    cfg = shield_stage2_cfg()
    cfg.expert_obs = True
    cfg.curriculum.random_start = True  # the expert needs no curriculum: every level from the start, none demoted
    cfg.curriculum.demote_below_s = 0.0
    return cfg


def _shield_distill_agent_cfg():
    from reasan.experts.distill import ShieldDistillAgentCfg

    return ShieldDistillAgentCfg()


def _nav_env(cfg):
    from reasan.tasks.nav import NavEnv

    return NavEnv(cfg)


def _nav_cfg():
    from reasan.tasks.nav import NavEnvCfg

    return NavEnvCfg()


def _nav_agent_cfg() -> RayAgentCfg:
    return RayAgentCfg(max_iterations=10000)


def _nav_distill_cfg():
    from reasan.tasks.nav import NavEnvCfg

    return NavEnvCfg(expert_obs=True)


def _nav_distill_agent_cfg():
    from reasan.experts.distill import NavDistillAgentCfg

    return NavDistillAgentCfg()


TASKS: dict[str, TaskSpec] = {
    spec.name: spec
    for spec in (
        TaskSpec("loco", "Go2 velocity tracking, stage 1 (omnidirectional commands)", "loco",
                 _loco_cfg, AgentCfg, _loco_env),
        TaskSpec("loco-stage2", "Go2 velocity tracking, stage 2 (heavier payloads, stronger pushes)", "loco",
                 _loco_stage2_cfg, AgentCfg, _loco_env),
        TaskSpec("loco-rough", "Go2 velocity tracking on rough ground (1-3 cm by curriculum row); resumes a loco run",
                 "loco", _loco_rough_cfg, AgentCfg, _loco_rough_env),
        TaskSpec("shield", "Safety shield, stage 1: static obstacles, random commands", "shield",
                 _shield_cfg, RayAgentCfg, _shield_env),
        TaskSpec("shield-stage2", "Safety shield, stage 2: + SoftChase obstacles by level, returning commands",
                 "shield", _shield_stage2_cfg, RayAgentCfg, _shield_env),
        TaskSpec("shield-distill", "Safety shield by imitation: DAgger distillation of the privileged safety expert "
                 "(reasan.experts) over the stage-2 scene; resumes in shield-stage2 for PPO fine-tuning", "shield",
                 _shield_distill_cfg, _shield_distill_agent_cfg, _shield_env),
        TaskSpec("nav", "Navigation over the frozen shield and loco: Scatter (+ ping-pong obstacles by level) "
                 "and Maze goals with Dijkstra guidance", "nav", _nav_cfg, _nav_agent_cfg, _nav_env),
        TaskSpec("nav-distill", "Navigation by imitation: DAgger distillation of the map expert (reasan.experts: "
                 "the scene's guidance, look-ahead, slowing for clearance and the goal) over the nav scene banks "
                 "through the frozen shield; resumes in nav for PPO fine-tuning", "nav",
                 _nav_distill_cfg, _nav_distill_agent_cfg, _nav_env),
    )
}


def get_task(name: str) -> TaskSpec:
    if name not in TASKS:
        raise ReasanError(f"unknown task {name!r}; valid tasks: {', '.join(TASKS)}")
    return TASKS[name]
