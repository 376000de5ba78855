"""``reasan-train estimator --collect``: record the exteroceptive estimator's data (paper Sec. III-D).

N parallel worlds of the physics shield task (the frozen loco walks the MuJoCo Go2, CPU) at curriculum
level 9 (3 SoftChase obstacles, speed U(0.5, 1.5) m/s), random and returning commands, no pushes. A shield
policy makes each input command safe; it sees the noise-free proprioception and the ground-truth rays
(11 origins x 3 layers, min-reduced, clipped at 3 m, / 3), as in the release's play script. Each 50 Hz step
records, per world:

* grid (30, 180) m: the Mid-360 frame. The sensor sits at MOUNT_POS_BASE_M in the base frame with the
  base's full orientation, shifted by a per-episode drift U(+-0.03) m per axis (base frame); it casts a
  6 000-ray sliding window over the synthetic scan pattern (per world, a random start in the table)
  against the ground and the obstacles. Ranges: miss -> 10 m, clip [0, 10], + U(+-0.1) m; points are
  re-expressed in the base frame from the *nominal* mount (the drift is an unknown calibration error)
  and binned about the base origin (reasan.raycast.lidar_grid: 2 deg bins, r < 3 m, empty = 3 m);
* imu (6): projected gravity + U(+-0.1), base angular velocity (rad/s, body) + U(+-0.1);
* rays (180): the ground-truth rays the shield saw, normalised (1.0 = 3 m);
* episode start: the world's first frame after a reset.

Both casts use this module's warp kernels, which return the same values as reasan.raycast.fan.cast_fan and
reasan.raycast.lidar.cast_lidar for every hit that can reach the 3 m outputs, several times faster: each
world's obstacles within CULL_M of the base, sorted by distance, bounding-circle tests before the exact
ones, one thread for the three layers of a GT ray (tests/estimator/test_collect.py compares them).

Frames go to episode-contiguous shards (reasan.estimator.dataset.ShardWriter) in OUT/train and OUT/val.
Rerunning continues each split after the frames already there (with a seed that depends on that count, so
a resumed session does not replay the first one's episodes); a split is done once it holds --frames
(--val-frames) frames, rounded up to a whole step of all worlds.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import zlib
from pathlib import Path

import torch

from reasan.errors import ReasanError
from reasan.estimator.dataset import ShardWriter
from reasan.interface import RAY_CLIP_M
from reasan.paths import MODELS_DIR, resolve_model_path
from reasan.progress import bar, set_quiet
from reasan.raycast.culled import NearObstacles, cast_gt_fan, obstacles_within
from reasan.raycast.fan import MULTI_ORIGINS_XY_M, fan_origins_w
from reasan.raycast.mid360 import Mid360, symmetric_noise

PASSTHROUGH = "passthrough"
"""--shield value that uses the input command itself as the safe command (before a shield is trained)."""

IMU_NOISE = 0.1
"""U(+-) on projected gravity and on angular velocity (rad/s)."""
COLLECT_LEVEL = 9
COLLECT_OBSTACLE_SPEED_M_S = (0.5, 1.5)
VAL_SEED_OFFSET = 1_000_003


class Collector:
    """N worlds of the physics shield env under a shield policy, producing one estimator frame per world
    and step: ``step() -> (grid_m (N, 30, 180), imu (N, 6), rays (N, 180), episode_start (N,) bool)``."""

    def __init__(self, num_envs: int = 64, shield: str | Path = MODELS_DIR / "shield", seed: int = 0,
                 loco_model: str | Path = MODELS_DIR / "loco", num_threads: int = 0, backend: str | None = "cpu"):
        import importlib.util

        from reasan.tasks.shield import ShieldEnv, ShieldEnvCfg

        if importlib.util.find_spec("warp") is None:
            raise ReasanError("data collection casts rays with warp-lang: pip install warp-lang==1.20.1")
        cfg = ShieldEnvCfg(num_envs=num_envs, seed=seed, fidelity="physics", stage=2,
                           loco_model=str(resolve_model_path(loco_model)), backend=backend, sim_device="cpu",
                           num_threads=num_threads)
        cfg.curriculum.fixed_level = COLLECT_LEVEL
        cfg.motion.speed_range_m_s = COLLECT_OBSTACLE_SPEED_M_S
        self.shield = self._load_shield(shield, num_envs)
        self.env = ShieldEnv(cfg)
        if self.env.device.type != "cpu":
            raise ReasanError(f"the collector runs on CPU MuJoCo; the env came up on {self.env.device}")
        self.num_envs = num_envs
        self.generator = torch.Generator().manual_seed(seed + 7919)
        self.lidar = Mid360(num_envs, self.generator)
        self.episode_start = torch.ones(num_envs, dtype=torch.bool)
        self.steps = 0
        self.episodes_ended = 0

    @staticmethod
    def _load_shield(shield, num_envs: int):
        if str(shield) == PASSTHROUGH:
            return None
        from reasan.policies.frozen import load_frozen
        from reasan.tasks.bodies import loco_policy_path

        path = resolve_model_path(shield)
        if not path.exists():
            raise ReasanError(f"shield model {str(path)!r} not found; train and export one (reasan-export RUN --out "
                              f"models/shield) or pass --shield {PASSTHROUGH}")
        # policy.pt of a folder: batched torch
        return load_frozen(loco_policy_path(path), "shield", num_envs, slot="the estimator's data collection")

    def _obstacles(self):
        return obstacles_within(self.env.layout, self.env.body.base_pos_w[:, :2])

    def gt_rays(self, near: NearObstacles) -> torch.Tensor:
        """(N, 180) ground-truth rays: 11 origins x 3 layers, distances from the base origin, min, clip 3 m, / 3."""
        body = self.env.body
        origins_xy = fan_origins_w(body.base_pos_w, body.base_yaw_rad, MULTI_ORIGINS_XY_M, (0.0,))[..., :2]
        dist = cast_gt_fan(origins_xy, body.base_pos_w, body.base_yaw_rad, near)
        return dist.amin(dim=1).clamp(max=RAY_CLIP_M) / RAY_CLIP_M

    @torch.no_grad()
    def step(self):
        """Record the current frame of every world, then advance one 50 Hz step."""
        env, body = self.env, self.env.body
        near = self._obstacles()
        rays = self.gt_rays(near)
        grid = self.lidar.scan(body.base_pos_w, body.loco.base_quat_w, near)
        imu = torch.cat([body.projected_gravity + symmetric_noise(IMU_NOISE, (self.num_envs, 3), self.generator),
                         body.base_ang_vel_b + symmetric_noise(IMU_NOISE, (self.num_envs, 3), self.generator)], dim=1)
        start = self.episode_start.clone()

        if self.shield is None:
            action = env.commands.clone()
        else:
            action = self.shield.act(env.proprio_obs(noise=False), rays).to(env.device).float()
        _, _, dones, _ = env.step(action)
        dones = dones.cpu().bool()
        ids = dones.nonzero(as_tuple=False).squeeze(-1)
        if ids.numel():
            if self.shield is not None:
                self.shield.reset(ids)
            self.lidar.reset(ids)
            self.episodes_ended += int(ids.numel())
        self.episode_start = dones
        self.steps += 1
        return grid, imu, rays, start


def split_seed(seed: int, split: str, frames_done: int) -> int:
    """The env seed of one session of one split: val differs from train, a resumed session from the first."""
    base = seed + (VAL_SEED_OFFSET if split == "val" else 0)
    return (base + zlib.crc32(f"{split}:{frames_done}".encode()) * (frames_done > 0)) % (2**31 - 1)


def _fmt_s(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}h{m:02d}m{s:02d}s" if h else f"{m}m{s:02d}s"


def collect_split(out_dir: Path, split: str, frames: int, num_envs: int, shield, seed: int,
                  frames_per_shard: int, loco_model, num_threads: int = 0, progress_s: float = 10.0,
                  log=print) -> dict:
    """Collect ``split`` into out_dir/split until it holds >= ``frames`` frames; returns a summary."""
    writer = ShardWriter(out_dir / split, frames_per_shard=frames_per_shard)
    done_before = writer.frames_written
    if done_before >= frames:
        log(f"{split}: {done_before} frames already in {out_dir / split} (>= {frames}); nothing to collect")
        return {"split": split, "frames": done_before, "new_frames": 0, "frames_per_s": 0.0}
    session_seed = split_seed(seed, split, done_before)
    collector = Collector(num_envs, shield, session_seed, loco_model, num_threads)
    log(f"{split}: collecting {frames - done_before} frames into {out_dir / split} ({num_envs} worlds, "
        f"{'resuming after ' + str(done_before) + ' frames, ' if done_before else ''}seed {session_seed}, "
        f"shield {shield})")
    added, t0, last = 0, time.monotonic(), time.monotonic()
    with writer, bar(frames, split, unit="frame", initial=done_before) as frames_bar:
        while done_before + added < frames:
            writer.add(*collector.step())
            added += num_envs
            frames_bar.update(num_envs)
            now = time.monotonic()
            if not frames_bar.disable and done_before + added < frames:
                continue  # the bar shows it; the periodic lines are for logs and the final line for both
            if now - last >= progress_s or done_before + added >= frames:
                last = now
                rate = added / max(now - t0, 1e-9)
                left = frames - done_before - added
                log(f"{split}: {done_before + added}/{frames} frames ({100.0 * (done_before + added) / frames:.1f} %), "
                    f"{rate:.0f} frames/s, ETA {_fmt_s(max(left, 0) / rate if rate > 0 else math.inf)}, "
                    f"{collector.episodes_ended} episodes ended")
    elapsed = time.monotonic() - t0
    return {"split": split, "frames": writer.frames_written, "new_frames": added,
            "frames_per_s": added / max(elapsed, 1e-9), "seconds": elapsed}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="reasan-train estimator --collect",
                                description="collect Mid-360 grids, IMU and ground-truth rays with the shield running")
    p.add_argument("--out", type=Path, required=True, help="data folder; writes OUT/train and OUT/val")
    p.add_argument("--frames", type=int, default=500_000, help="train frames (default 500000)")
    p.add_argument("--val-frames", type=int, default=None, help="validation frames (default frames / 10)")
    p.add_argument("--num-envs", type=int, default=64, help="parallel worlds (default 64)")
    p.add_argument("--shield", default=str(MODELS_DIR / "shield"),
                   help=f"shield model (folder, policy.pt, .onnx, checkpoint) or {PASSTHROUGH!r} "
                        f"(default models/shield)")
    p.add_argument("--loco", default=str(MODELS_DIR / "loco"), help="frozen loco model (default models/loco)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--frames-per-shard", type=int, default=8192)
    p.add_argument("--num-threads", type=int, default=0, help="MuJoCo threads (default 0 = all cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr (drawn only on a terminal)")
    return p


def collect_main(argv: list[str]) -> list[dict]:
    """Parse ``argv`` (the options after ``reasan-train estimator --collect``) and collect train, then val."""
    args = build_parser().parse_args(argv)
    set_quiet(args.quiet)
    val_frames = args.frames // 10 if args.val_frames is None else args.val_frames
    if args.frames < 0 or val_frames < 0:
        raise ReasanError(f"--frames and --val-frames must be >= 0, got {args.frames} and {val_frames}")
    if args.num_envs < 1 or args.frames_per_shard < 1:
        raise ReasanError(f"--num-envs and --frames-per-shard must be >= 1, got {args.num_envs} and "
                          f"{args.frames_per_shard}")
    log = lambda msg: print(msg, flush=True)  # noqa: E731
    summaries = []
    for split, frames in (("train", args.frames), ("val", val_frames)):
        summaries.append(collect_split(args.out, split, frames, args.num_envs, args.shield, args.seed,
                                       args.frames_per_shard, args.loco, args.num_threads, log=log))
    return summaries


if __name__ == "__main__":
    collect_main(sys.argv[1:])
