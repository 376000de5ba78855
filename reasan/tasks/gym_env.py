"""A task as a gymnasium vector environment: numpy in and out, same-step autoreset, time-outs as truncations.

Observation space: by default a Dict of every observation group of the task, in the task's order (loco:
actor 45, critic 88; shield: proprio 12, rays 180, priv 6, critic_rays 540; nav: proprio 11, rays 180, priv 5,
critic_rays 540), each an unbounded float32 Box (D,), so nothing is lost. ``obs_groups`` instead gives one
float32 Box of those groups concatenated, e.g. ("actor",) or ("proprio", "rays"), the policies' own inputs:
gymnasium 1.4's vector observation wrappers (FilterObservation, FlattenObservation) refuse same-step
autoreset envs. Action space: an unbounded float32 Box (A,), what the rsl-rl policies emit (loco: 12 joint
offsets; shield and nav: a velocity command that the body clamps to the loco limits).
"""

from __future__ import annotations

import dataclasses
import difflib
from typing import Any, Sequence

import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from tensordict import TensorDict

from reasan import config
from reasan.errors import ReasanError
from reasan.tasks.env import BatchedEnv
from reasan.tasks.registry import get_task


def _numpy(x: torch.Tensor) -> np.ndarray:
    """A host copy: the task reuses some observation buffers in place."""
    return x.detach().to("cpu", copy=True).numpy()


class TaskVectorEnv(VectorEnv):
    """The N episodes of one BatchedEnv behind gymnasium's VectorEnv API.

    ``step(actions (N, A))`` returns obs (float32 {group: (N, D)}, or (N, sum D) with obs_groups), reward (N,)
    float64, terminated (N,) bool (failures), truncated (N,) bool (time-outs, a failure on the time-limit step
    included, and physics-instability resets, whose last obs may be non-finite) and infos. Ended episodes
    restart within the step (``AutoresetMode.SAME_STEP``): obs starts the next episode, ``infos["final_obs"]``
    (object (N,)) holds the ended one's last obs (one env's) where ``infos["_final_obs"]`` is True, else None.
    ``infos["log"]`` holds the task's statistics of the episodes that ended (scalars, as rsl-rl logs them:
    ``/episode_reward/<term>`` per second, ``/termination/<reason>`` fractions, curriculum); per-env returns
    and lengths come from ``gymnasium.wrappers.vector.RecordEpisodeStatistics``.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, env: BatchedEnv, obs_groups: Sequence[str] | str | None = None):
        env.keep_final_obs = True
        self._env: BatchedEnv | None = env
        self.num_envs = env.num_envs
        sizes = {group: value.shape[1:] for group, value in env.get_observations().items()}
        if obs_groups is None:
            self.single_observation_space = spaces.Dict({
                group: spaces.Box(-np.inf, np.inf, shape=tuple(shape), dtype=np.float32)
                for group, shape in sizes.items()}, sort_keys=False)
        else:
            obs_groups = (obs_groups,) if isinstance(obs_groups, str) else tuple(obs_groups)
            unknown = [group for group in obs_groups if group not in sizes]
            if unknown or not obs_groups:
                raise ReasanError(f"obs_groups {list(obs_groups)}: choose from {', '.join(sizes)}")
            size = sum(sizes[group].numel() for group in obs_groups)
            self.single_observation_space = spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float32)
        self.obs_groups = obs_groups
        self.single_action_space = spaces.Box(-np.inf, np.inf, shape=(env.num_actions,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    @property
    def task(self) -> BatchedEnv:
        """The wrapped BatchedEnv (torch tensors, TensorDict observations, curriculum state)."""
        if self._env is None:
            raise ReasanError("this vector env is closed; make a new one with gymnasium.make_vec")
        return self._env

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Restart all N episodes; a seed reseeds the task's random stream (start states, commands,
        randomisation, noise; scene banks stay those of the config's seed)."""
        super().reset(seed=seed)
        if options:
            raise ReasanError(f"reset options {sorted(options)} are not supported; reset() restarts all envs")
        if seed is not None:
            self.task.generator.manual_seed(seed)
        return self._obs(self.task.reset()), {}

    def step(self, actions):
        actions = np.asarray(actions, dtype=np.float32)
        if actions.shape != self.action_space.shape:
            raise ReasanError(f"actions have shape {actions.shape}; expected {self.action_space.shape} "
                              f"(num_envs, action size)")
        task = self.task
        obs, reward, dones, extras = task.step(torch.from_numpy(actions).to(task.device))
        # BatchedEnv ranks a time-out over a failure on the same step (rsl-rl bootstraps time-outs).
        truncated = _numpy(extras["time_outs"])
        terminated = _numpy(dones) & ~truncated
        infos: dict[str, Any] = {"log": {k: _numpy(v) if isinstance(v, torch.Tensor) else v
                                         for k, v in extras["log"].items()}}
        if "final_obs" in extras:
            infos["final_obs"], infos["_final_obs"] = self._final_obs(extras["final_obs"], terminated | truncated)
        return self._obs(obs), _numpy(reward).astype(np.float64), terminated, truncated, infos

    def _obs(self, obs: TensorDict) -> dict[str, np.ndarray] | np.ndarray:
        """{group: (B, D)}, or (B, sum D) with obs_groups, of a TensorDict of batch B."""
        if self.obs_groups is None:
            return {group: _numpy(obs[group].float()) for group in self.single_observation_space}
        return _numpy(torch.cat([obs[group].flatten(1).float() for group in self.obs_groups], dim=1))

    def _final_obs(self, ended: TensorDict, done: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-env last observations (object (N,)) from the done envs' TensorDict (D, ...), and the mask."""
        rows = self._obs(ended)
        final = np.full(self.num_envs, None, dtype=object)
        for row, env_id in enumerate(np.flatnonzero(done)):
            final[env_id] = rows[row] if isinstance(rows, np.ndarray) else {g: v[row] for g, v in rows.items()}
        return final, done

    def close_extras(self, **kwargs) -> None:
        self._env = None  # frees the simulator with the last reference


def make_vector_env(task: str, num_envs: int, cfg: Any = None, overrides: Sequence[str] = (),
                    obs_groups: Sequence[str] | str | None = None, **fields: Any) -> TaskVectorEnv:
    """gymnasium's vector entry point for a registered task: its default config (or ``cfg``), then top-level
    ``fields`` (e.g. episode_length_s=2.0, backend="cpu", seed=1), then ``overrides`` in reasan-train's
    ``--set`` form (e.g. "rewards.alive=0.5"), with ``num_envs`` worlds; ``obs_groups`` as TaskVectorEnv's."""
    spec = get_task(task)
    default = spec.env_cfg()
    if cfg is None:
        cfg = default
    elif type(cfg) is not type(default):
        raise ReasanError(f"cfg is a {type(cfg).__name__}; task {task!r} takes a {type(default).__name__}")
    if num_envs < 1:
        raise ReasanError(f"num_envs must be at least 1, got {num_envs}")
    names = [f.name for f in dataclasses.fields(cfg)]
    for name, value in fields.items():
        if name not in names:
            close = difflib.get_close_matches(name, names, n=3, cutoff=0.5)
            hint = f"closest: {', '.join(close)}; " if close else ""
            raise ReasanError(f"unknown config field {name!r} of task {task!r}; {hint}"
                              f"nested fields go in overrides=['rewards.alive=0.5']")
        setattr(cfg, name, value)
    config.apply_overrides(cfg, list(overrides))
    cfg.num_envs = num_envs
    return TaskVectorEnv(spec.make_env(cfg), obs_groups)
