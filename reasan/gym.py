"""Gymnasium ids of the registered tasks: importing this module registers ``reasan/<Task>-Go2-v0`` for each.

    import gymnasium, reasan.gym
    envs = gymnasium.make_vec("reasan/Loco-Go2-v0", num_envs=64, episode_length_s=10.0)

``gymnasium.make_vec("reasan.gym:reasan/Loco-Go2-v0", ...)`` imports this module itself (gymnasium 1.4 loads
no plugin entry points, so an import is how ids get registered). Keyword arguments reach
``reasan.tasks.gym_env.make_vector_env``. Registering imports neither torch nor a simulator.
"""

from __future__ import annotations

from typing import Any

import gymnasium

from reasan.errors import ReasanError
from reasan.tasks.registry import TASKS

NAMESPACE = "reasan"
VECTOR_ENTRY_POINT = "reasan.tasks.gym_env:make_vector_env"


def gym_id(task: str) -> str:
    """The gymnasium id of a task name: 'loco-stage2' -> 'reasan/Loco-Stage2-Go2-v0'."""
    return f"{NAMESPACE}/{'-'.join(part.capitalize() for part in task.split('-'))}-Go2-v0"


GYM_IDS: dict[str, str] = {gym_id(name): name for name in TASKS}
"""gymnasium id -> task name."""


def register() -> None:
    """Register every task's id (those already registered are left as they are)."""
    for env_id, task in GYM_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, vector_entry_point=VECTOR_ENTRY_POINT, kwargs={"task": task})


def make_vec(env_id: str, num_envs: int = 1, **kwargs: Any) -> gymnasium.vector.VectorEnv:
    """``gymnasium.make_vec`` for a reasan id; an unknown one is an error that lists them all."""
    if env_id not in GYM_IDS:
        raise ReasanError(f"unknown gymnasium id {env_id!r}; reasan ids: {', '.join(GYM_IDS)}")
    return gymnasium.make_vec(env_id, num_envs=num_envs, **kwargs)


register()
