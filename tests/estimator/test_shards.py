"""Shards on disk: episode-contiguous writing from parallel worlds, histories across shard borders,
padding, resuming a writer, and corrupt shards being reported and skipped."""

import json
import os

import numpy as np
import pytest

from reasan.errors import ReasanError
from reasan.estimator.dataset import ShardDataset, ShardWarning, ShardWriter

STEPS = 40
STARTS = ({0, 13, 30}, {0, 25})
"""Per world: the steps at which a new episode starts."""


def frame_id(world, t):
    return 1 + world * STEPS + t


def write_two_worlds(out, frames_per_shard=16, max_buffered_frames=10, first_id=0):
    """Two worlds for STEPS steps; every array of a frame encodes its id (grid as exact float16 integers).
    Returns {frame id: ids of its history, oldest first} built from the streams themselves."""
    expected, episode = {}, [[], []]
    with ShardWriter(out, frames_per_shard=frames_per_shard, max_buffered_frames=max_buffered_frames) as writer:
        for t in range(STEPS):
            ids = [first_id + frame_id(w, t) for w in range(2)]
            start = np.array([t in STARTS[w] for w in range(2)])
            for w in range(2):
                episode[w] = [ids[w]] if start[w] else episode[w] + [ids[w]]
                expected[ids[w]] = episode[w][-15:]
            grid = np.broadcast_to(np.array(ids, float)[:, None, None], (2, 30, 180))
            imu = np.array([[i, i + 0.5, 0, 0, 0, -1] for i in ids])
            rays = np.repeat(np.array(ids, float)[:, None] / 3.0, 180, axis=1)
            writer.add(grid, imu, rays, start)
    return expected, writer


def check_item(item, history):
    grid, imu, rays = (x.numpy() for x in item)
    pad = 15 - len(history)
    assert grid.shape == (15, 30, 180) and imu.shape == (15, 6) and rays.shape == (180,)
    assert (grid[:pad] == 0).all()
    np.testing.assert_allclose(grid[pad:, 0, 0] * 3.0, history, rtol=1e-6)
    assert (grid[pad:] == grid[pad:, :1, :1]).all()
    np.testing.assert_array_equal(imu[:pad, 0], history[0])  # padded with the episode's first frame
    np.testing.assert_array_equal(imu[pad:, 0], history)
    np.testing.assert_allclose(rays * 3.0, history[-1], rtol=1e-6)


def test_round_trip_across_worlds_episodes_and_shard_borders(tmp_path):
    expected, writer = write_two_worlds(tmp_path)
    assert writer.frames_written == 2 * STEPS
    shards = sorted(tmp_path.glob("shard_*"))
    assert len(shards) == 5 and sorted(os.listdir(shards[0])) == [
        "episode.npy", "grid.npy", "imu.npy", "index.json", "rays.npy", "step.npy"]
    assert np.load(shards[0] / "grid.npy").dtype == np.float16
    for shard in shards:  # episodes contiguous and in order inside every shard
        episode, step = np.load(shard / "episode.npy"), np.load(shard / "step.npy")
        for e in np.unique(episode):
            where = np.flatnonzero(episode == e)
            assert (np.diff(where) == 1).all() and (np.diff(step[where]) == 1).all()
    data = ShardDataset(tmp_path)
    assert len(data) == 2 * STEPS and data.skipped == []
    seen = set()
    for i in range(len(data)):
        item = data[i]
        fid = round(float(item[2][0]) * 3.0)
        check_item(item, expected[fid])
        seen.add(fid)
    assert seen == set(expected)
    shard_of = {int(i): n for n, shard in enumerate(shards) for i in np.load(shard / "imu.npy")[:, 0]}
    assert any(len({shard_of[i] for i in h}) > 1 for h in expected.values() if len(h) == 15)  # full histories across borders


def find(data, fid):
    return next(data[i] for i in range(len(data)) if round(float(data[i][2][0]) * 3.0) == fid)


def test_padding_at_the_start_of_an_episode(tmp_path):
    write_two_worlds(tmp_path)
    data = ShardDataset(tmp_path)
    first = find(data, frame_id(0, 13))  # world 0's second episode starts at step 13
    grid, imu, _ = (x.numpy() for x in first)
    assert (grid[:14] == 0).all() and (grid[14] * 3.0 == frame_id(0, 13)).all()
    assert (imu == imu[14]).all()
    grid, imu, _ = (x.numpy() for x in find(data, frame_id(0, 16)))
    assert (grid[:11] == 0).all() and (imu[:12, 0] == frame_id(0, 13)).all()
    np.testing.assert_array_equal(imu[11:, 0], [frame_id(0, t) for t in range(13, 17)])


def test_writer_resumes_after_the_last_complete_shard(tmp_path):
    write_two_worlds(tmp_path, frames_per_shard=32)
    (tmp_path / ".shard_000099.tmp").mkdir()  # a killed writer's leftover
    expected, writer = write_two_worlds(tmp_path, frames_per_shard=32, first_id=1000)
    assert writer.frames_written == 4 * STEPS
    assert not (tmp_path / ".shard_000099.tmp").exists()
    names = sorted(p.name for p in tmp_path.glob("shard_*"))
    assert names == [f"shard_{i:06d}" for i in range(6)]
    data = ShardDataset(tmp_path)
    assert len(data) == 4 * STEPS
    check_item(find(data, 1000 + frame_id(1, 39)), expected[1000 + frame_id(1, 39)])


def test_add_rejects_wrong_shapes(tmp_path):
    writer = ShardWriter(tmp_path)
    with pytest.raises(ValueError, match=r"grid_m must be \(2, 30, 180\)"):
        writer.add(np.zeros((2, 180, 30)), np.zeros((2, 6)), np.zeros((2, 180)), np.ones(2, bool))
    with pytest.raises(ValueError, match=r"imu must be \(2, 6\)"):
        writer.add(np.zeros((2, 30, 180)), np.zeros((2, 3)), np.zeros((2, 180)), np.ones(2, bool))


def corrupt(shard, how):
    if how == "truncated":
        path = shard / "grid.npy"
        os.truncate(path, path.stat().st_size // 2)
    elif how == "missing":
        (shard / "rays.npy").unlink()
    else:  # index says more frames than the (intact) files hold
        index = json.loads((shard / "index.json").read_text())
        index["frames"] += 1
        (shard / "index.json").write_text(json.dumps(index))


@pytest.mark.parametrize("how, verify, message", [
    ("truncated", True, r"grid\.npy: CRC-32 mismatch \(corrupt or truncated\); shard frames 32-47 skipped"),
    ("truncated", False, r"grid\.npy: unreadable .*; shard frames 32-47 skipped"),
    ("missing", True, r"rays\.npy: missing; shard frames 32-47 skipped"),
    ("count", True, r"grid\.npy: 16 frames, index says 17; shard frames 32-48 skipped"),
])
def test_bad_shard_is_reported_and_skipped(tmp_path, how, verify, message):
    expected, _ = write_two_worlds(tmp_path)
    corrupt(tmp_path / "shard_000002", how)
    with pytest.warns(ShardWarning, match=r"shard_000002/" + message) as caught:
        data = ShardDataset(tmp_path, verify=verify)
    assert len(caught) == 1 and "\n" not in str(caught[0].message)
    assert [p.name for p, _ in data.skipped] == ["shard_000002"]
    assert len(data) == 2 * STEPS - 16
    for i in range(len(data)):  # the rest loads; histories never reach across the missing frames
        grid, imu, rays = (x.numpy() for x in data[i])
        fid = round(float(rays[0]) * 3.0)
        pad = int((grid[:, 0, 0] == 0).sum())
        history = imu[pad:, 0].astype(int).tolist()
        assert history == expected[fid][-len(history):]
        assert all(np.diff(history) == 1)


def test_a_folder_without_readable_shards_is_a_one_line_error(tmp_path):
    with pytest.raises(ReasanError, match="no readable shards"):
        ShardDataset(tmp_path)
