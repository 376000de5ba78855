"""``reasan-train estimator --collect``: record the exteroceptive estimator's data (facts sections 5 and 7).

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
from dataclasses import dataclass
from pathlib import Path

import torch

from reasan.devices import warp_device
from reasan.errors import ReasanError
from reasan.interface import RAY_CLIP_M
from reasan.paths import MODELS_DIR, resolve_model_path
from reasan.estimator.dataset import ShardWriter
from reasan.raycast.fan import LAYER_HEIGHTS_M, MULTI_ORIGINS_XY_M, fan_angles_rad, fan_origins_w
from reasan.raycast.lidar import noisy_ranges
from reasan.raycast.lidar_grid import bin_points, hit_points_base
from reasan.raycast.lidar_pattern import MOUNT_POS_BASE_M, RAYS_PER_FRAME, cached_pattern, directions_sensor_frame
from reasan.raycast.primitives import ray_box, ray_cylinder

try:
    import warp as wp

    wp.config.quiet = True
except ImportError:
    wp = None

PASSTHROUGH = "passthrough"
"""--shield value that uses the input command itself as the safe command (before a shield is trained)."""

IMU_NOISE = 0.1
"""U(+-) on projected gravity and on angular velocity (rad/s)."""
LIDAR_DRIFT_M = 0.03
LIDAR_RANGE_NOISE_M = 0.1
LIDAR_MAX_RANGE_M = 10.0
COLLECT_LEVEL = 9
COLLECT_OBSTACLE_SPEED_M_S = (0.5, 1.5)
VAL_SEED_OFFSET = 1_000_003
CULL_M = 3.6
"""Nothing farther than this (obstacle gap from the base origin, ray length) can reach the 3 m outputs:
a GT ray starts <= 0.45 m from the base and is clipped at 3 m from it; a LiDAR point is kept at r < 3 m
from the base, its sensor sits <= 0.33 m from the base and its range noise is 0.1 m."""

if wp is not None:

    @wp.func
    def _circle_entry(ox: float, oy: float, dx: float, dy: float, cx: float, cy: float, radius: float) -> wp.vec2:
        # ray parameters (t_in, t_out) where the ray's horizontal projection crosses the circle; t_in > t_out: never
        a = dx * dx + dy * dy
        if a < 1.0e-12:  # vertical ray: inside the circle for all t, or never
            ex = ox - cx
            ey = oy - cy
            if ex * ex + ey * ey > radius * radius:
                return wp.vec2(1.0, -1.0)
            return wp.vec2(-1.0e30, 1.0e30)
        fx = cx - ox
        fy = cy - oy
        along = fx * dx + fy * dy
        perp = fx * dy - fy * dx
        chord2 = radius * radius * a - perp * perp
        if chord2 < 0.0:
            return wp.vec2(1.0, -1.0)
        half = wp.sqrt(chord2)
        return wp.vec2((along - half) / a, (along + half) / a)

    @wp.func
    def _hit(o: wp.vec3, d: wp.vec3, kk: int, cx: float, cy: float, hx: float, hy: float, yaw: float, h: float,
             bound: float, best: float) -> float:
        # ray_box / ray_cylinder behind a bounding-circle and height test that skips obstacles the ray cannot
        # reach before `best`
        span = _circle_entry(o[0], o[1], d[0], d[1], cx, cy, bound)
        if span[0] > span[1] or span[1] < 0.0 or span[0] >= best:
            return -1.0
        if d[2] >= 0.0 and o[2] + d[2] * wp.max(span[0], 0.0) > h:  # above the top and climbing
            return -1.0
        if kk == 0:
            return ray_cylinder(o, d, cx, cy, hx, h)
        return ray_box(o, d, cx, cy, hx, hy, yaw, h)

    @wp.kernel
    def _gt_fan_kernel(
        origins_xy: wp.array3d(dtype=wp.float32), reference: wp.array2d(dtype=wp.float32),
        layers: wp.array(dtype=wp.float32), yaw: wp.array(dtype=wp.float32), angles: wp.array(dtype=wp.float32),
        kind: wp.array2d(dtype=wp.int32), center: wp.array3d(dtype=wp.float32), half: wp.array3d(dtype=wp.float32),
        obst_yaw: wp.array2d(dtype=wp.float32), height: wp.array2d(dtype=wp.float32),
        bound: wp.array2d(dtype=wp.float32), gap: wp.array2d(dtype=wp.float32), num_obstacles: int, cap: float,
        dist_out: wp.array3d(dtype=wp.float32),
    ):
        # one thread per (world, origin, ray), all layers at once: a horizontal ray meets an obstacle at the
        # same t at every height inside it
        w, o, r = wp.tid()
        ox = origins_xy[w, o, 0]
        oy = origins_xy[w, o, 1]
        rx = ox - reference[w, 0]
        ry = oy - reference[w, 1]
        offset = wp.sqrt(rx * rx + ry * ry)
        heading = yaw[w] + angles[r]
        along = wp.vec3(wp.cos(heading), wp.sin(heading), 0.0)
        start = wp.vec3(ox, oy, 0.0)
        best0 = float(cap)
        best1 = float(cap)
        best2 = float(cap)
        z0 = reference[w, 2] + layers[0]
        z1 = reference[w, 2] + layers[1]
        z2 = reference[w, 2] + layers[2]
        for k in range(num_obstacles):
            if gap[w, k] - offset > wp.max(best0, wp.max(best1, best2)):
                break  # sorted by gap from the reference: no later obstacle comes closer
            kk = kind[w, k]
            if kk < 0:
                continue
            h = height[w, k]
            t = _hit(start, along, kk, center[w, k, 0], center[w, k, 1], half[w, k, 0], half[w, k, 1],
                     obst_yaw[w, k], 1.0e6, bound[w, k], wp.max(best0, wp.max(best1, best2)))
            if t < 0.0:
                continue
            if z0 >= 0.0 and z0 <= h and t < best0:
                best0 = t
            if z1 >= 0.0 and z1 <= h and t < best1:
                best1 = t
            if z2 >= 0.0 and z2 <= h and t < best2:
                best2 = t
        out = float(1.0e6)
        for layer in range(3):
            t = best0
            dz = layers[0]
            if layer == 1:
                t = best1
                dz = layers[1]
            if layer == 2:
                t = best2
                dz = layers[2]
            if t < cap:
                hx = rx + t * along[0]
                hy = ry + t * along[1]
                out = wp.min(out, wp.sqrt(hx * hx + hy * hy + dz * dz))
        dist_out[w, o, r] = out

    @wp.kernel
    def _lidar_culled_kernel(
        origin: wp.array2d(dtype=wp.float32), reference: wp.array2d(dtype=wp.float32),
        base_quat: wp.array2d(dtype=wp.float32), dirs: wp.array3d(dtype=wp.float32),
        kind: wp.array2d(dtype=wp.int32), center: wp.array3d(dtype=wp.float32), half: wp.array3d(dtype=wp.float32),
        obst_yaw: wp.array2d(dtype=wp.float32), height: wp.array2d(dtype=wp.float32),
        bound: wp.array2d(dtype=wp.float32), gap: wp.array2d(dtype=wp.float32), top: wp.array(dtype=wp.float32),
        num_obstacles: int, cap: float, dist_out: wp.array2d(dtype=wp.float32),
    ):
        w, r = wp.tid()
        q = wp.quat(base_quat[w, 1], base_quat[w, 2], base_quat[w, 3], base_quat[w, 0])  # warp: xyzw
        o = wp.vec3(origin[w, 0], origin[w, 1], origin[w, 2])
        d = wp.quat_rotate(q, wp.vec3(dirs[w, r, 0], dirs[w, r, 1], dirs[w, r, 2]))
        rx = o[0] - reference[w, 0]
        ry = o[1] - reference[w, 1]
        offset = wp.sqrt(rx * rx + ry * ry)
        horizontal = wp.sqrt(d[0] * d[0] + d[1] * d[1])
        best = float(cap)
        found = int(0)
        if d[2] < -1.0e-12:
            tg = -o[2] / d[2]
            if tg >= 0.0 and tg < best:
                best = tg
                found = 1
        reach = best  # obstacles are tested up to here; a climbing ray leaves them above the tallest top
        if d[2] > 1.0e-12 and o[2] <= top[w]:
            reach = wp.min(reach, (top[w] - o[2]) / d[2])
        for k in range(num_obstacles):
            if gap[w, k] - offset > reach * horizontal:
                break  # sorted by gap from the reference: no later obstacle comes closer
            kk = kind[w, k]
            if kk < 0:
                continue
            t = _hit(o, d, kk, center[w, k, 0], center[w, k, 1], half[w, k, 0], half[w, k, 1], obst_yaw[w, k],
                     height[w, k], bound[w, k], best)
            if t >= 0.0 and t < best:
                best = t
                reach = wp.min(reach, t)
                found = 1
        if found == 0:
            best = 1.0e6
        dist_out[w, r] = best


def _f32(x: torch.Tensor) -> torch.Tensor:
    return x.to(dtype=torch.float32).contiguous()


def _bounding_radius(kind: torch.Tensor, half_extent_m: torch.Tensor) -> torch.Tensor:
    """Radius (N, K) of a circle about each obstacle's centre holding its footprint (a hair larger)."""
    return torch.where(kind == 1, half_extent_m.norm(dim=-1), half_extent_m[..., 0]) * 1.001 + 1.0e-4


@dataclass
class NearObstacles:
    """Each world's obstacles near a reference point, sorted by ``gap`` (N, K) (bounding-circle distance from
    the reference, inf for padding), padded with unused slots (kind -1); ``top`` (N,) the tallest height."""

    kind: torch.Tensor
    center_xy_m: torch.Tensor
    half_extent_m: torch.Tensor
    yaw_rad: torch.Tensor
    height_m: torch.Tensor
    bound_m: torch.Tensor
    gap_m: torch.Tensor
    top_m: torch.Tensor

    def kernel_inputs(self) -> list:
        return [wp.from_torch(self.kind.to(torch.int32).contiguous())] + [
            wp.from_torch(_f32(t)) for t in (self.center_xy_m, self.half_extent_m, self.yaw_rad, self.height_m,
                                             self.bound_m, self.gap_m)]


def obstacles_within(layout, xy: torch.Tensor, radius_m: float = CULL_M) -> NearObstacles:
    """Each world's obstacles whose bounding circle comes within radius_m of xy (N, 2), nearest first."""
    bound = _bounding_radius(layout.kind, layout.half_extent_m)
    gap = (layout.center_xy_m - xy[:, None, :]).norm(dim=-1) - bound
    near = layout.active & (gap < radius_m)
    k = max(int(near.sum(dim=1).max()), 1)
    gap = torch.where(near, gap, torch.full_like(gap, math.inf))
    gap, idx = gap.topk(k, dim=1, largest=False)

    def take(t: torch.Tensor) -> torch.Tensor:
        return torch.gather(t, 1, idx.view(*idx.shape, *([1] * (t.ndim - 2))).expand(*idx.shape, *t.shape[2:]))

    used = torch.isfinite(gap)
    height = take(layout.height_m)
    top = torch.where(used, height, torch.zeros_like(height)).amax(dim=1)
    return NearObstacles(torch.where(used, take(layout.kind), torch.full_like(idx, -1, dtype=layout.kind.dtype)),
                         take(layout.center_xy_m), take(layout.half_extent_m), take(layout.yaw_rad), height,
                         take(bound), torch.where(used, gap, torch.full_like(gap, 1.0e30)), top)


def cast_gt_fan(origins_xy_w: torch.Tensor, reference_w: torch.Tensor, yaw_rad: torch.Tensor, near: NearObstacles,
                layer_heights_m=LAYER_HEIGHTS_M, cap_m: float = CULL_M) -> torch.Tensor:
    """Distances (N, O, 180) from reference_w (N, 3) to the first hit of horizontal rays from each origin
    origins_xy_w (N, O, 2) at the three layer heights above the reference, min over the layers; the same
    values as reasan.raycast.fan.cast_fan for hits closer than cap_m along their ray (others read 1e6)."""
    n, num_origins, _ = origins_xy_w.shape
    dev = origins_xy_w.device
    if len(layer_heights_m) != 3:
        raise ValueError(f"the fused fan kernel takes 3 layers, got {len(layer_heights_m)}")
    dist = torch.empty(n, num_origins, len(fan_angles_rad()), device=dev)
    wp.init()
    wp.launch(_gt_fan_kernel, dim=tuple(dist.shape), device=warp_device(dev), inputs=[
        wp.from_torch(_f32(origins_xy_w)), wp.from_torch(_f32(reference_w)),
        wp.from_torch(torch.tensor(layer_heights_m, dtype=torch.float32, device=dev)), wp.from_torch(_f32(yaw_rad)),
        wp.from_torch(fan_angles_rad().to(dev)), *near.kernel_inputs(), int(near.kind.shape[1]), float(cap_m),
        wp.from_torch(dist)])
    return dist


def cast_lidar_culled(origin_w: torch.Tensor, reference_w: torch.Tensor, base_quat_w: torch.Tensor,
                      directions: torch.Tensor, near: NearObstacles, cap_m: float = CULL_M) -> torch.Tensor:
    """Ranges (N, R) from the sensor origins origin_w (N, 3) along directions (N, R, 3) (sensor frame = base
    frame, rotated by base_quat_w wxyz) to the ground plane or an obstacle; the same values as
    reasan.raycast.lidar.cast_lidar for hits closer than cap_m (others read reasan.raycast.lidar.LIDAR_MISS_M, 1e6). ``near`` holds the
    obstacles sorted by gap from reference_w (N, 3)."""
    n, dev = origin_w.shape[0], origin_w.device
    out = torch.empty(n, directions.shape[1], device=dev)
    wp.init()
    wp.launch(_lidar_culled_kernel, dim=tuple(out.shape), device=warp_device(dev), inputs=[
        wp.from_torch(_f32(origin_w)), wp.from_torch(_f32(reference_w)), wp.from_torch(_f32(base_quat_w)),
        wp.from_torch(_f32(directions)), *near.kernel_inputs(), wp.from_torch(_f32(near.top_m)),
        int(near.kind.shape[1]), float(cap_m), wp.from_torch(out)])
    return out


def _uniform(half: float, shape, generator: torch.Generator) -> torch.Tensor:
    return half * (2.0 * torch.rand(shape, generator=generator) - 1.0)


class Mid360:
    """The simulated Mid-360 of N worlds: sliding pattern window, per-episode drift, range grid."""

    def __init__(self, num_worlds: int, generator: torch.Generator, rays_per_frame: int = RAYS_PER_FRAME):
        pattern = torch.from_numpy(cached_pattern().copy())
        self.dirs_s = directions_sensor_frame(pattern).float()  # (M, 3)
        self.rays_per_frame = rays_per_frame
        self.generator = generator
        frames_in_table = max(len(pattern) // rays_per_frame, 1)
        self.window = torch.randint(0, frames_in_table, (num_worlds,), generator=generator)
        self.drift_b = torch.zeros(num_worlds, 3)
        self.mount = torch.tensor(MOUNT_POS_BASE_M, dtype=torch.float32)
        self.reset(torch.arange(num_worlds))

    def reset(self, ids: torch.Tensor) -> None:
        """New per-episode drift for these worlds."""
        if ids.numel():
            self.drift_b[ids] = _uniform(LIDAR_DRIFT_M, (int(ids.numel()), 3), self.generator)

    def directions(self) -> torch.Tensor:
        """(N, R, 3) the rays of each world's current pattern window, sensor frame (= base frame: not rotated)."""
        rows = (self.window[:, None] * self.rays_per_frame + torch.arange(self.rays_per_frame)[None]) % len(self.dirs_s)
        return self.dirs_s[rows]

    def origin_w(self, base_pos_w: torch.Tensor, base_quat_w: torch.Tensor) -> torch.Tensor:
        """(N, 3) the true sensor origins: nominal mount + this episode's drift, carried by the base pose."""
        from reasan.geometry import quat_rotate

        return base_pos_w + quat_rotate(base_quat_w, self.mount[None] + self.drift_b)

    def scan(self, base_pos_w: torch.Tensor, base_quat_w: torch.Tensor, near: NearObstacles) -> torch.Tensor:
        """One frame (N, 30, 180) m from the base poses (wxyz quaternion) and each world's obstacles near the
        base (``obstacles_within``); advances the pattern window."""
        dirs = self.directions()
        # the drift moves the true sensor origin; the points below are placed from the nominal mount
        rng = cast_lidar_culled(self.origin_w(base_pos_w, base_quat_w), base_pos_w, base_quat_w, dirs, near)
        rng = noisy_ranges(rng, LIDAR_RANGE_NOISE_M, LIDAR_MAX_RANGE_M, self.generator)
        points, valid = hit_points_base(self.mount, dirs, rng)
        self.window += 1
        return bin_points(points, valid)


class Collector:
    """N worlds of the physics shield env under a shield policy, producing one estimator frame per world
    and step: ``step() -> (grid_m (N, 30, 180), imu (N, 6), rays (N, 180), episode_start (N,) bool)``."""

    def __init__(self, num_envs: int = 64, shield: str | Path = MODELS_DIR / "shield", seed: int = 0,
                 loco_model: str | Path = MODELS_DIR / "loco", num_threads: int = 0, backend: str | None = "cpu"):
        from reasan.tasks.shield import ShieldEnv, ShieldEnvCfg

        if wp is None:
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
        policy = load_frozen(loco_policy_path(path), "shield", num_envs)  # policy.pt of a folder: batched torch
        policy.check_obs_dim(12 + 180, "the shield task (proprio 12 + rays 180)")
        return policy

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
        imu = torch.cat([body.projected_gravity + _uniform(IMU_NOISE, (self.num_envs, 3), self.generator),
                         body.base_ang_vel_b + _uniform(IMU_NOISE, (self.num_envs, 3), self.generator)], dim=1)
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
    with writer:
        while done_before + added < frames:
            writer.add(*collector.step())
            added += num_envs
            now = time.monotonic()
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
    return p


def collect_main(argv: list[str]) -> list[dict]:
    """Parse ``argv`` (the options after ``reasan-train estimator --collect``) and collect train, then val."""
    args = build_parser().parse_args(argv)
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
