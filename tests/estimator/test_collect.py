"""Estimator data collection: shard contents, resuming, the culled casters against the reference ones, and
a shield policy's LSTM rows reset with their worlds. 4 worlds of the physics shield env, a few dozen steps."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

pytest.importorskip("warp")

from reasan import config  # noqa: E402
from reasan.estimator.collect import MULTI_ORIGINS_XY_M, Collector, collect_main  # noqa: E402
from reasan.estimator.dataset import ShardDataset, complete_shards  # noqa: E402
from reasan.raycast.fan import cast_fan, fan_origins_w, normalized_rays  # noqa: E402
from reasan.raycast.lidar import cast_lidar  # noqa: E402
from reasan.raycast.lidar_grid import hit_points_base  # noqa: E402
from reasan.raycast.lidar_pattern import MOUNT_POS_BASE_M  # noqa: E402


def load_split(folder):
    shards = complete_shards(folder)
    arrays = {key: np.concatenate([np.load(f / f"{key}.npy") for f, _ in shards])
              for key in ("grid", "imu", "rays", "episode", "step")}
    return shards, arrays


def test_collect_writes_checked_shards_and_resumes(tmp_path, capsys):
    out = tmp_path / "data"
    argv = ["--out", str(out), "--val-frames", "20", "--num-envs", "4", "--shield", "passthrough",
            "--frames-per-shard", "32", "--num-threads", "1", "--seed", "5"]
    summaries = collect_main(argv + ["--frames", "60"])
    assert [s["frames"] for s in summaries] == [60, 20]
    assert "frames/s" in capsys.readouterr().out

    shards, a = load_split(out / "train")
    assert [index["frames"] for _, index in shards] == [32, 28]
    grid, imu, rays = a["grid"].astype(np.float32), a["imu"], a["rays"]
    assert grid.shape == (60, 30, 180) and imu.shape == (60, 6) and rays.shape == (60, 180)
    assert grid.min() >= 0.0 and grid.max() <= 3.0 and (grid == 3.0).mean() > 0.5  # empty cells hold 3 m
    assert rays.min() >= 0.0 and rays.max() <= 1.0 and rays.min() < 0.5  # obstacles around
    gravity = imu[:, :3]
    assert np.all(np.abs(gravity[:, 2] + 1.0) < 0.3) and np.all(np.abs(imu) < 20.0)
    # obstacles within 1.5 m show up in the grid (one frame covers only a ~15 deg band of elevations, which
    # sweeps the field in ~12 frames: a frame whose band looks above the obstacles may see nothing)
    near = rays.min(axis=1) < 0.5
    assert near.sum() >= 10
    seen = grid.reshape(len(grid), -1).min(axis=1) < 3.0
    assert seen[near].mean() >= 0.6
    for episode in np.unique(a["episode"][near]):
        assert seen[a["episode"] == episode].any()
    # each world's first frame starts an episode; within a shard an episode's frames run 0, 1, 2, ...
    starts = a["step"] == 0
    assert starts.sum() >= 4 and len(np.unique(a["episode"])) == len(np.unique(a["episode"][starts]))
    for _, index in shards:
        assert index["first_frame"] in (0, 32)

    train, val = ShardDataset(out / "train"), ShardDataset(out / "val")
    assert len(train) == 60 and len(val) == 20
    g, i, r = train[59]
    assert g.shape == (15, 30, 180) and i.shape == (15, 6) and r.shape == (180,)
    assert float(g.max()) <= 1.0 and torch.isfinite(i).all()
    # val is another seed: other worlds, other numbers
    _, v = load_split(out / "val")
    assert not np.allclose(v["rays"][:4], rays[:4])

    # rerun with more frames: the existing shards stay, new ones follow, val (already full) is left alone
    before = {f.name: json.loads((f / "index.json").read_text()) for f, _ in shards}
    val_before = {f.name: idx for f, idx in complete_shards(out / "val")}
    summaries = collect_main(argv + ["--frames", "100"])
    assert [s["new_frames"] for s in summaries] == [40, 0]
    shards2, a2 = load_split(out / "train")
    assert len(a2["step"]) == 100 and len(ShardDataset(out / "train")) == 100
    for f, index in shards2:
        if f.name in before:
            assert index == before[f.name]
    assert [idx["first_frame"] for _, idx in shards2][len(before):] == [60, 92]
    assert np.array_equal(a2["grid"][:60], a["grid"])
    assert a2["episode"][60:].min() > a["episode"].max()  # the resumed session starts new episodes
    assert not np.allclose(a2["rays"][60:64], a["rays"][:4])  # ...with another seed
    assert {f.name: idx for f, idx in complete_shards(out / "val")} == val_before
    # the same command again has nothing left to do
    assert [s["new_frames"] for s in collect_main(argv + ["--frames", "100"])] == [0, 0]


def tiny_shield_checkpoint(path):
    """A model_3.pt of the shield family with random weights of a tiny agent (as reasan-train writes it)."""
    from tensordict import TensorDict

    from reasan.policies.agent import RayAgentCfg, RayEncoderCfg, RecurrentModelCfg
    from reasan.policies.ray_model import RayRNNModel

    agent = RayAgentCfg(model=RecurrentModelCfg(rnn_hidden_dim=16, hidden_dims=(32, 16)),
                        actor_rays=RayEncoderCfg(conv_channels=(2, 2, 2), mlp_dims=(16,), out_dim=8),
                        critic_rays=RayEncoderCfg(conv_channels=(2, 2, 2), mlp_dims=(16,), out_dim=8))
    dims = {"proprio": 12, "priv": 6, "rays": 180, "critic_rays": 540}
    infos = {"reasan": 1, "task": "shield", "family": "shield", "env_cfg": {}, "agent_cfg": config.to_dict(agent),
             "obs_dims": dims, "num_actions": 3, "total_env_steps": 0, "train_seconds": 0.0, "env_state": {}}
    rsl = agent.to_rsl_rl()
    groups = rsl["obs_groups"]["actor"]
    torch.manual_seed(0)
    actor = RayRNNModel(TensorDict({g: torch.zeros(1, dims[g]) for g in groups}, batch_size=[1]), {"actor": groups},
                        "actor", 3, **{k: v for k, v in rsl["actor"].items() if k != "class_name"})
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"actor_state_dict": actor.state_dict(), "iter": 3, "infos": infos}, path)
    return path


def test_collector_casts_match_reference_and_shield_rows_reset(tmp_path):
    c = Collector(4, tiny_shield_checkpoint(tmp_path / "shield" / "model_3.pt"), seed=2, num_threads=1)
    for _ in range(8):
        c.step()
    body, lay = c.env.body, c.env.layout
    everything = (lay.kind, lay.center_xy_m, lay.half_extent_m, lay.yaw_rad, lay.height_m)
    near = c._obstacles()
    # GT rays: the fused, culled fan equals cast_fan over every obstacle (11 origins x 3 layers)
    ref = cast_fan(fan_origins_w(body.base_pos_w, body.base_yaw_rad, MULTI_ORIGINS_XY_M), body.base_yaw_rad,
                   *everything, torch.zeros_like(lay.center_xy_m), reference_w=body.base_pos_w).distance_m
    expected = normalized_rays(ref)
    assert (expected < 1.0).any()
    torch.testing.assert_close(c.gt_rays(near), expected, atol=1e-5, rtol=0)
    # LiDAR: the culled caster equals cast_lidar for every hit that can land in the 3 m grid
    dirs, quat = c.lidar.directions(), body.loco.base_quat_w
    origin = c.lidar.origin_w(body.base_pos_w, quat)
    from reasan.raycast.culled import cast_lidar_culled

    ref = cast_lidar(origin - quat_rotate_mount(quat), quat, MOUNT_POS_BASE_M, dirs, *everything)
    got = cast_lidar_culled(origin, body.base_pos_w, quat, dirs, near)
    points, _ = hit_points_base(torch.tensor(MOUNT_POS_BASE_M), dirs, ref.clamp(max=10.0))
    keep = points.norm(dim=-1) < 3.25
    assert keep.sum() > 1000
    torch.testing.assert_close(got[keep], ref[keep], atol=1e-4, rtol=0)

    # a world that times out starts a new episode and its shield LSTM row is zeroed (others keep theirs)
    assert c.shield.h.abs().sum() > 0
    c.env.episode_length_buf[1] = c.env.max_episode_length - 1
    c.step()
    done = c.episode_start
    assert bool(done[1])
    assert float(c.shield.h[:, 1].abs().sum()) == 0.0
    assert all(float(c.shield.h[:, w].abs().sum()) > 0 for w in range(4) if not done[w])
    _, _, _, start = c.step()
    assert torch.equal(start, done)


def quat_rotate_mount(quat):
    from reasan.geometry import quat_rotate

    return quat_rotate(quat, torch.tensor(MOUNT_POS_BASE_M).expand(len(quat), 3))
