"""Training loop over rsl-rl's PPO: one progress line per iteration, TensorBoard, atomic resumable checkpoints."""

from __future__ import annotations

import collections
import contextlib
import io
import os
import datetime
import time
from pathlib import Path

import torch
from rsl_rl.runners import OnPolicyRunner
from torch.profiler import record_function
from torch.utils.tensorboard import SummaryWriter

from reasan import config
from reasan.deploy.model_check import interface_record
from reasan.experts.distill import DISTILLATION, PPO, is_distillation, load_into, to_checkpoint, weight_actions
from reasan.experts.teacher import CLEAN_RAYS_GROUP, EXPERT_GROUP
from reasan.errors import ReasanError
from reasan.policies.agent import AgentCfg
from reasan.tasks.registry import TaskSpec
from reasan.train.checkpoint import deferred_interrupts, latest_checkpoint, load_checkpoint, save_atomic
from reasan.train.storage import TrajectoryStorage


class ReasanRunner(OnPolicyRunner):
    """rsl-rl's on-policy runner whose process group also forms on CPU (gloo), so that multi-process
    training runs and is tested without GPUs; on CUDA it is NCCL with one GPU per local rank, as rsl-rl."""

    def _configure_multi_gpu(self) -> None:
        self.gpu_world_size = int(os.getenv("WORLD_SIZE", "1"))
        self.is_distributed = self.gpu_world_size > 1
        self.gpu_local_rank = int(os.getenv("LOCAL_RANK", "0"))
        self.gpu_global_rank = int(os.getenv("RANK", "0"))
        if not self.is_distributed:
            self.cfg["multi_gpu"] = None
            return
        self.cfg["multi_gpu"] = {"global_rank": self.gpu_global_rank, "local_rank": self.gpu_local_rank,
                                 "world_size": self.gpu_world_size}
        backend = "gloo"
        if str(self.device).startswith("cuda"):
            if self.device != f"cuda:{self.gpu_local_rank}":
                raise ReasanError(f"rank {self.gpu_global_rank} runs on {self.device}; expected cuda:{self.gpu_local_rank}")
            torch.cuda.set_device(self.gpu_local_rank)
            backend = "nccl"
        if not torch.distributed.is_initialized():
            torch.distributed.init_process_group(backend=backend, rank=self.gpu_global_rank, world_size=self.gpu_world_size)


def checkpoint_infos(task: TaskSpec, env_cfg, agent_cfg: AgentCfg, env) -> dict:
    obs = env.get_observations()
    return {
        "reasan": 1,
        "task": task.name,
        "family": task.family,
        "env_cfg": config.to_dict(env_cfg),
        "agent_cfg": config.to_dict(agent_cfg),
        "obs_dims": {k: int(v.shape[-1]) for k, v in obs.items()},
        "num_actions": int(env.num_actions),
        **interface_record(task.family),  # joint order, observation and ray layouts, for reasan.deploy.model_check
    }


PRIVILEGED_ONLY_GROUPS = (EXPERT_GROUP, CLEAN_RAYS_GROUP)
"""Observation groups that only a teacher reads: a checkpoint may have them or not."""


def check_compatible(infos: dict, expected: dict, path: Path) -> None:
    """Raise a one-line error when a checkpoint does not fit the task being trained."""
    if infos["family"] != expected["family"]:
        raise ReasanError(f"checkpoint {str(path)!r} is for task {infos['task']!r} (family {infos['family']!r}); "
                          f"expected a {expected['family']!r} checkpoint for task {expected['task']!r}")
    dims = lambda d: {k: v for k, v in d.items() if k not in PRIVILEGED_ONLY_GROUPS}  # noqa: E731
    if dims(infos["obs_dims"]) != dims(expected["obs_dims"]) or infos["num_actions"] != expected["num_actions"]:
        raise ReasanError(f"checkpoint {str(path)!r} has obs sizes {infos['obs_dims']} and {infos['num_actions']} actions; "
                          f"task {expected['task']!r} needs {expected['obs_dims']} and {expected['num_actions']}")


def mean_logs(logs: dict[str, list]) -> dict[str, float]:
    """Each key's mean over the iteration's steps. The env logs 0-d device tensors (or floats) so that its step
    never waits for the device; here the tensors are read back in one transfer, and the floats never go to the
    device (each would be a synchronous host-to-device copy)."""
    sums = {k: sum(float(v) for v in vs if not isinstance(v, torch.Tensor)) for k, vs in logs.items()}
    on_device = {k: [v for v in vs if isinstance(v, torch.Tensor)] for k, vs in logs.items()}
    on_device = {k: vs for k, vs in on_device.items() if vs}
    if on_device:
        device = next(iter(on_device.values()))[0].device
        totals = torch.stack([torch.stack([v.to(device, torch.float32) for v in vs]).sum() for vs in on_device.values()])
        for k, total in zip(on_device, totals.tolist()):
            sums[k] += total
    return {k: sums[k] / len(vs) for k, vs in logs.items()}


def fused_adam(adam: torch.optim.Adam) -> torch.optim.Adam:
    """A fresh fused Adam over the same parameters and settings (before any step: no state to carry)."""
    return torch.optim.Adam(adam.param_groups[0]["params"], **{k: v for k, v in adam.defaults.items()
                                                               if k not in ("foreach", "fused")}, fused=True)


class Trainer:
    """Runs PPO on one env; ``train`` may be called once per process."""

    def __init__(self, task: TaskSpec, env_cfg, agent_cfg: AgentCfg, env, run_dir: Path, device: str = "cpu",
                 resume: Path | None = None):
        self.task, self.env_cfg, self.agent_cfg, self.env = task, env_cfg, agent_cfg, env
        self.run_dir = Path(run_dir)
        self.device = device
        if agent_cfg.ppo.num_mini_batches > env.num_envs:  # recurrent mini-batches are groups of whole envs
            raise ReasanError(f"agent.ppo.num_mini_batches={agent_cfg.ppo.num_mini_batches} needs at least that many "
                              f"envs, got {env.num_envs}; raise --num-envs or lower agent.ppo.num_mini_batches")
        if str(device).startswith("cuda"):
            torch.backends.cuda.matmul.allow_tf32 = agent_cfg.tf32
            torch.backends.cudnn.allow_tf32 = agent_cfg.tf32
            # rsl-rl builds a torch Normal at every act and forward; its argument checks would read a device bool
            # back, a host sync each (sampling without one: reasan.policies.distribution)
            torch.distributions.Distribution.set_default_validate_args(False)
        with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints whole model reprs at construction
            self.runner = ReasanRunner(env, agent_cfg.to_rsl_rl(), log_dir=None, device=device)
        self.alg = self.runner.alg
        if is_distillation(self.alg):
            weight_actions(self.alg, tuple(agent_cfg.action_loss_weights), int(env.num_actions))
        else:
            if agent_cfg.sync_free_batches:
                self.alg.storage = TrajectoryStorage.like(self.alg.storage)
            if agent_cfg.fused_adam and str(device).startswith("cuda") and type(self.alg.optimizer) is torch.optim.Adam:
                self.alg.optimizer = fused_adam(self.alg.optimizer)
        self.world_size = self.runner.gpu_world_size
        self.is_main = self.runner.gpu_global_rank == 0
        """Only rank 0 logs and writes checkpoints; every rank steps its own envs."""
        self.distilling = is_distillation(self.alg)
        self.infos = dict(checkpoint_infos(task, env_cfg, agent_cfg, env), algorithm=DISTILLATION if self.distilling else PPO)
        self.start_iteration = 0
        self.ppo_start_iteration = 0
        """Where PPO took over from another algorithm's actor (the critic warm-up counts from here)."""
        self.last_losses: dict[str, float] = {}
        """The last update's mean losses (rsl-rl's names: surrogate, value, ... or behavior)."""
        self.last_saved: tuple[int, Path] | None = None
        """(iteration, path) of the last checkpoint this trainer wrote."""
        self.total_env_steps = 0
        self.train_seconds = 0.0
        if resume is not None:
            self._resume(latest_checkpoint(resume))
        if agent_cfg.random_episode_starts:  # once, on the fresh env: later train() calls continue its clocks
            env.spread_episode_starts()

    def _resume(self, path: Path) -> None:
        ckpt = load_checkpoint(path, map_location=self.device)
        check_compatible(ckpt["infos"], self.infos, path)
        # across algorithms only the actor carries over; a checkpoint slimmed to its weights resumes with a fresh optimizer
        note = load_into(self.alg, ckpt)
        self.start_iteration = int(ckpt["iter"]) + 1
        self.ppo_start_iteration = self.start_iteration if note and not self.distilling else int(
            ckpt["infos"].get("ppo_start_iteration", 0))
        if note:
            print(f"{path.name} was trained by {ckpt['infos'].get('algorithm', PPO)}: {note}")
        self.total_env_steps = int(ckpt["infos"].get("total_env_steps", 0))
        self.train_seconds = float(ckpt["infos"].get("train_seconds", 0.0))
        self.env.load_state_dict(ckpt["infos"].get("env_state", {}))
        print(f"resumed from {path} at iteration {self.start_iteration}")

    def save(self, iteration: int) -> Path | None:
        if not self.is_main:
            return None
        saved = to_checkpoint(self.alg.save())
        saved["iter"] = iteration
        infos = dict(self.infos, total_env_steps=self.total_env_steps, train_seconds=self.train_seconds,
                     ppo_start_iteration=self.ppo_start_iteration,
                     saved_at=datetime.datetime.now().isoformat(timespec="seconds"))
        infos["env_state"] = self.env.state_dict()
        saved["infos"] = infos
        path = self.run_dir / f"model_{iteration}.pt"
        with deferred_interrupts():  # an interrupt during the save arrives once last_saved names the file
            save_atomic(saved, path)
            self.last_saved = (iteration, path)
        return path

    def train(self, num_iterations: int, max_minutes: float | None = None, verbose: bool = True) -> Path:
        """Run ``num_iterations`` more iterations (or until ``max_minutes``); return the last checkpoint.

        A later call continues from where the previous one stopped."""
        env, alg, steps = self.env, self.alg, self.agent_cfg.num_steps_per_env
        writer = SummaryWriter(log_dir=str(self.run_dir), flush_secs=10) if self.is_main else None
        verbose = verbose and self.is_main
        rewards_hist, lengths_hist = collections.deque(maxlen=100), collections.deque(maxlen=100)
        cur_reward = torch.zeros(env.num_envs, device=self.device)
        cur_length = torch.zeros(env.num_envs, device=self.device)
        obs = env.get_observations().to(self.device)
        alg.train_mode()
        if self.world_size > 1:
            alg.broadcast_parameters()
        start, end = self.start_iteration, self.start_iteration + num_iterations
        started = time.time()
        completed, last_path = start - 1, None
        try:
            for it in range(start, end):
                t0 = time.time()
                logs: dict[str, list[float]] = collections.defaultdict(list)
                ended, ended_reward, ended_length = [], [], []
                expert_drives = self.distilling and it < getattr(self.agent_cfg, "expert_drives_iterations", 0)
                frozen_actor = self._freeze_actor(it)
                with torch.inference_mode(), record_function("reasan.collect"):
                    for _ in range(steps):
                        with record_function("reasan.collect.act"):
                            actions = alg.act(obs)
                        if expert_drives:  # DAgger warm-up: the teacher's labels drive
                            actions = alg.transition.privileged_actions
                        with record_function("reasan.collect.env_step"):
                            obs, rew, dones, extras = env.step(actions.to(env.device))
                        obs, rew, dones = obs.to(self.device), rew.to(self.device), dones.to(self.device)
                        with record_function("reasan.collect.store"):
                            alg.process_env_step(obs, rew, dones, extras)
                        cur_reward += rew
                        cur_length += 1
                        # episode returns stay on the device until the iteration ends: no host sync per step
                        done = dones.bool()
                        ended.append(done)
                        ended_reward.append(cur_reward.clone())
                        ended_length.append(cur_length.clone())
                        cur_reward.masked_fill_(done, 0.0)
                        cur_length.masked_fill_(done, 0.0)
                        for key, value in extras.get("log", {}).items():
                            logs[key].append(value)
                    done = torch.stack(ended)
                    rewards_hist.extend(torch.stack(ended_reward)[done].tolist())
                    lengths_hist.extend(torch.stack(ended_length)[done].tolist())
                    collect_s = time.time() - t0
                    with record_function("reasan.returns"):
                        alg.compute_returns(obs)
                with record_function("reasan.update"):  # labels for reasan-bench update's profile
                    losses, stats = alg.update()
                self.last_losses = losses
                if frozen_actor is not None:
                    self._thaw_actor(frozen_actor)
                completed = it
                iter_s = time.time() - t0
                self.total_env_steps += steps * env.num_envs * self.world_size
                self.train_seconds += iter_s
                if writer is not None:
                    self._log(writer, it, logs, losses, stats, rewards_hist, lengths_hist,
                              steps * env.num_envs * self.world_size, iter_s, collect_s, end, started, max_minutes, verbose)
                if (it + 1) % self.agent_cfg.save_interval == 0:
                    last_path = self.save(it)
                if max_minutes is not None and self._all_ranks_agree(time.time() - started > max_minutes * 60.0):
                    if verbose:
                        print(f"time budget of {max_minutes:g} min reached at iteration {it}")
                    break
        finally:  # also on Ctrl-C: the last completed iteration is saved
            if completed >= start:
                last_path = self.save(completed)
                self.start_iteration = completed + 1
                if verbose:  # "it N/M" counts from 1, file names from 0: say so where the two meet
                    print(f"saved {last_path} (after iteration {completed + 1}; checkpoint names count from 0)")
            if writer is not None:
                writer.close()
        if self.world_size > 1:
            self.check_ranks_in_sync()
        return last_path

    def _freeze_actor(self, it: int) -> float | None:
        """During the critic warm-up, stop the actor's gradients; returns the learning rate to restore."""
        if self.distilling or it >= self.ppo_start_iteration + self.agent_cfg.critic_warmup_iterations \
                or self.ppo_start_iteration == 0:
            return None
        for p in self.alg.actor.parameters():
            p.requires_grad_(False)
        return self.alg.learning_rate

    def _thaw_actor(self, learning_rate: float) -> None:
        """Undo _freeze_actor; the adaptive schedule saw no KL from a frozen actor, so its rate is reset."""
        for p in self.alg.actor.parameters():
            p.requires_grad_(True)
        self.alg.learning_rate = learning_rate
        for group in self.alg.optimizer.param_groups:
            group["lr"] = learning_rate

    def _all_ranks_agree(self, flag: bool) -> bool:
        """True on every rank when any rank says so, so that all ranks leave the loop together."""
        if self.world_size == 1:
            return flag
        value = torch.tensor([float(flag)], device=self.device)
        torch.distributed.all_reduce(value, op=torch.distributed.ReduceOp.MAX)
        return bool(value.item())

    def check_ranks_in_sync(self) -> float:
        """Max abs difference of actor and critic weights between rank 0 and any other rank (0.0 when
        the gradient all-reduce kept them identical); rank 0 prints it."""
        params = torch.cat([p.detach().flatten() for m in (self.alg.actor, self.alg.critic) for p in m.parameters()])
        gathered = [torch.empty_like(params) for _ in range(self.world_size)]
        torch.distributed.all_gather(gathered, params)
        diff = max(float((g - gathered[0]).abs().max()) for g in gathered)
        if self.is_main:
            print(f"weights of {self.world_size} ranks: max abs difference {diff:.3e}")
        return diff

    def _log(self, writer, it, logs, losses, stats, rewards_hist, lengths_hist, batch, iter_s, collect_s, end, started,
             max_minutes, verbose):
        for key, value in mean_logs(logs).items():
            writer.add_scalar(key.lstrip("/"), value, it)
        for key, value in losses.items():
            writer.add_scalar(f"Loss/{key}", value, it)
        for key, value in stats.items():
            writer.add_scalar(key, value, it)
        fps = batch / iter_s
        writer.add_scalar("Perf/env_steps_per_s", fps, it)
        writer.add_scalar("Perf/collection_s", collect_s, it)
        mean_reward = sum(rewards_hist) / len(rewards_hist) if rewards_hist else float("nan")
        mean_length = sum(lengths_hist) / len(lengths_hist) if lengths_hist else float("nan")
        if rewards_hist:
            writer.add_scalar("Train/mean_reward", mean_reward, it)
            writer.add_scalar("Train/mean_episode_length", mean_length, it)
        elapsed = time.time() - started
        eta_s = elapsed / (it + 1 - self.start_iteration) * (end - it - 1)
        if max_minutes is not None:
            eta_s = min(eta_s, max(max_minutes * 60.0 - elapsed, 0.0))
        if not verbose:
            return
        # a dash until the first episode ends (there is no mean yet)
        reward = f"{mean_reward:8.2f}" if rewards_hist else f"{'-':>8}"
        length = f"{mean_length:6.1f}" if lengths_hist else f"{'-':>6}"
        imitation = f"imitation loss {losses['behavior']:.4f} | " if "behavior" in losses else ""
        print(f"it {it + 1}/{end} | reward {reward} | ep_len {length} | {imitation}"
              f"{fps:8.0f} steps/s | env-steps {self.total_env_steps:.3e} | "
              f"ETA {datetime.timedelta(seconds=int(eta_s))}", flush=True)
