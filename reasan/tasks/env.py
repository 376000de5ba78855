"""The VecEnv adapter over BatchedSim for rsl-rl-lib: step loop, resets, episode logging.

A task subclasses BatchedEnv and fills in the hooks; everything is batched over worlds.
"""

from __future__ import annotations

import abc

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict
from torch.profiler import record_function

from reasan.sim import BatchedSim


class BatchedEnv(VecEnv, abc.ABC):
    """N parallel episodes of one task on one BatchedSim.

    Subclasses provide ``_apply_actions``, ``_update_state``, ``_reward_terms``, ``_terminations``,
    ``_reset_envs``, ``_step_events`` and ``_observations``. Rewards are the weighted sum of the
    terms times the policy step ``step_dt``; per-term episode sums are logged at reset as
    ``/episode_reward/<term>`` (per second of episode).
    """

    step_dt: float
    keep_final_obs: bool = False
    """Put the ended episodes' last observations (TensorDict (done envs in env order, ...)) in
    ``extras["final_obs"]`` before resetting them: gymnasium's same-step autoreset hands them out."""

    def __init__(self, cfg, sim: BatchedSim, step_dt: float, num_actions: int, seed: int):
        self.cfg = cfg
        self.sim = sim
        self.num_envs = sim.num_worlds
        self.num_actions = num_actions
        self.device = sim.device
        self.step_dt = step_dt
        self.max_episode_length = int(round(cfg.episode_length_s / step_dt))
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        self._unstable_count = torch.zeros((), dtype=torch.long, device=self.device)
        self._sum_names: tuple[str, ...] = ()
        """The reward terms summed over episodes so far: the columns of ``_sums`` (N, terms)."""
        self._sums = torch.zeros(self.num_envs, 0, device=self.device)
        self._sum_columns: dict[tuple[str, ...], torch.Tensor] = {}
        self._weights_key: tuple = ()
        self._weights = torch.zeros(0, device=self.device)
        self._obs: TensorDict | None = None

    @property
    def unstable_resets(self) -> int:
        """Worlds reset after a simulation failure so far (a host read: the step itself never syncs for it)."""
        return int(self._unstable_count)

    def spread_episode_starts(self) -> None:
        """Start each env's episode clock at a random step of its episode (rsl-rl's ``init_at_random_ep_len``), so that
        episodes end spread over time. Without it every env of a fresh run steps in lock-step from its spawn, and for
        the first episode length each batch holds one phase of the episode only (all starts, then all finishes)."""
        self.episode_length_buf.random_(0, self.max_episode_length, generator=self.generator)

    # -- hooks ---------------------------------------------------------------------------------------
    @abc.abstractmethod
    def _apply_actions(self, actions: torch.Tensor) -> None:
        """Turn policy actions (N, num_actions) into targets and step the sim."""

    @abc.abstractmethod
    def _update_state(self) -> None:
        """Refresh derived state (frames, contacts, timers) after physics."""

    @abc.abstractmethod
    def _reward_terms(self) -> dict[str, tuple[float, torch.Tensor]]:
        """Nonzero-weight terms: name -> (weight, unweighted value (N,))."""

    @abc.abstractmethod
    def _terminations(self) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """(terminated (N,) bool, reasons name -> (N,) bool) for non-timeout episode ends."""

    @abc.abstractmethod
    def _reset_envs(self, env_ids: torch.Tensor) -> dict[str, float | torch.Tensor]:
        """Reset these episodes; return scalars to log (e.g. curriculum): floats or 0-d tensors."""

    @abc.abstractmethod
    def _step_events(self) -> None:
        """Interval events after resets: command resampling, pushes."""

    @abc.abstractmethod
    def _observations(self) -> TensorDict:
        """Observation groups (actor, critic) of the current state."""

    def state_dict(self) -> dict:
        """Curriculum state worth keeping in checkpoints (none by default)."""
        return {}

    def load_state_dict(self, state: dict) -> None:
        """Restore what ``state_dict`` returned."""

    def _combine_rewards(self, terms: dict[str, tuple[float, torch.Tensor]], terminated: torch.Tensor,
                         weighted: torch.Tensor | None = None) -> torch.Tensor:
        """Weighted sum times step_dt; tasks override to clip or add terms after clipping. ``weighted``: the terms'
        weight x value x step_dt, (N, terms) in ``terms``' order (``_weighted``), computed here when not given."""
        return (self._weighted(terms) if weighted is None else weighted).sum(dim=1)

    def _weighted(self, terms: dict[str, tuple[float, torch.Tensor]]) -> torch.Tensor:
        """(N, terms): each term's weight x value x step_dt, in ``terms``' order, as one batched product (a few
        kernels a step rather than a few per term: on CUDA each launch costs host time)."""
        key = tuple((name, float(weight)) for name, (weight, _) in terms.items())
        if key != self._weights_key:  # a host-to-device copy, once per set of terms
            self._weights_key = key
            self._weights = torch.tensor([w for _, w in key], dtype=torch.float32, device=self.device)
        values = torch.stack([value.to(torch.float32) for _, value in terms.values()], dim=1)
        return values * self._weights * self.step_dt

    def _accumulate_episode_sums(self, names: tuple[str, ...], per_step: torch.Tensor) -> None:
        """Add this step's (N, len(names)) weighted terms to the episode sums; a term seen for the first time gets a
        zero column (terms may switch on mid-run, e.g. the loco's gait terms)."""
        if names == self._sum_names:
            self._sums += per_step
            return
        new = tuple(n for n in names if n not in self._sum_names)
        if new:
            self._sum_names += new
            self._sums = torch.cat([self._sums, self._sums.new_zeros(self.num_envs, len(new))], dim=1)
            self._sum_columns.clear()
        if names not in self._sum_columns:
            self._sum_columns[names] = torch.tensor([self._sum_names.index(n) for n in names], device=self.device)
        self._sums.index_add_(1, self._sum_columns[names], per_step)

    def episode_sum(self, name: str) -> torch.Tensor:
        """Reward term ``name``'s sum over each running episode, (N,) (a view of one (N, terms) buffer)."""
        return self._sums[:, self._sum_names.index(name)]

    # -- VecEnv --------------------------------------------------------------------------------------
    def get_observations(self) -> TensorDict:
        if self._obs is None:
            self._obs = self._observations()
        return self._obs

    def reset(self) -> TensorDict:
        self._reset_and_log(torch.arange(self.num_envs, device=self.device), {})
        self._obs = self._observations()
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        with self.sim.env_step_context():
            return self._step(actions)

    def _step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        with record_function("reasan.env.physics"):  # ranges for reasan-bench update's profile
            unstable = self._apply_actions(actions)
        self.episode_length_buf += 1
        self._update_state()

        terms = self._reward_terms()
        terminated, reasons = self._terminations()
        terminated = terminated & ~unstable
        time_outs = (self.episode_length_buf >= self.max_episode_length) | unstable
        weighted = self._weighted(terms)
        reward = torch.nan_to_num(self._combine_rewards(terms, terminated, weighted), nan=0.0, posinf=0.0, neginf=0.0)
        reward.masked_fill_(unstable, 0.0)  # a boolean index would wait for the device
        self._accumulate_episode_sums(tuple(terms), torch.nan_to_num(weighted) * ~unstable[:, None])

        dones = terminated | time_outs
        log: dict[str, float | torch.Tensor] = {}
        extras = {"time_outs": time_outs, "log": log}
        env_ids = dones.nonzero(as_tuple=False).squeeze(-1)
        if env_ids.numel() > 0:
            if self.keep_final_obs:
                extras["final_obs"] = self._observations()[env_ids]
            # log values stay 0-d device tensors: the trainer reads them all at once when the iteration ends
            ended = max(int(env_ids.numel()), 1)
            names = [*reasons, "time_out"]
            flags = torch.stack([*(flag & terminated for flag in reasons.values()), time_outs & ~unstable], dim=1)
            shares = flags[env_ids].float().sum(dim=0) / ended
            for i, name in enumerate(names):
                log[f"/termination/{name}"] = shares[i]
            with record_function("reasan.env.resets"):
                self._reset_and_log(env_ids, log)
        self._unstable_count = self._unstable_count + unstable.sum()  # a new tensor: earlier logs keep their value
        log["/sim/unstable_resets_total"] = self._unstable_count.float()
        with record_function("reasan.env.events"):
            self._step_events()
        with record_function("reasan.env.observations"):
            self._obs = self._observations()
        return self._obs, reward, dones, extras

    def _reset_and_log(self, env_ids: torch.Tensor, log: dict) -> None:
        episode_s = (self.episode_length_buf[env_ids].float() * self.step_dt).clamp(min=self.step_dt)
        if self._sum_names:
            per_s = (self._sums[env_ids] / episode_s[:, None]).mean(dim=0)
            for i, name in enumerate(self._sum_names):
                log[f"/episode_reward/{name}"] = per_s[i]
        log.update(self._reset_envs(env_ids))  # the task still sees the ended episodes' sums and lengths
        self._sums.index_fill_(0, env_ids, 0.0)
        self.episode_length_buf.index_fill_(0, env_ids, 0)
