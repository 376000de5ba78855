"""Estimator data on disk: episode-contiguous shards of .npy files, written while simulating, read by
memory-mapping.

Layout of a data folder (one per split, e.g. ``train/`` and ``val/``)::

    shard_000000/  grid.npy (F, 30, 180) float16 m | imu.npy (F, 6) float32 | rays.npy (F, 180) float32
                   (normalised, 1.0 = 3 m) | episode.npy (F,) int64 | step.npy (F,) int32 | index.json
    shard_000001/  ...

``episode`` is a writer-wide episode id and ``step`` the frame's position in that episode (0 = first
frame). Within a shard each episode piece is contiguous and in time order; an episode may continue in
a later shard. index.json holds the frame count, the shard's first frame in the writer's numbering
and a CRC-32 per file. A shard folder appears only complete (written under a temporary name, then
renamed), so a killed collection loses at most the frames not yet in a shard.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import warnings
import zlib
from collections import deque
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from reasan.errors import ReasanError
from reasan.interface import GRID_ELEVATION_BINS, GRID_RANGE_M, HISTORY_FRAMES, IMU_DIM, NUM_RAYS

SHARD_FORMAT = "reasan-estimator-shard"
SHARD_VERSION = 1
INDEX_FILE = "index.json"
ARRAYS: dict[str, tuple[np.dtype, tuple[int, ...]]] = {
    "grid": (np.dtype(np.float16), (GRID_ELEVATION_BINS, NUM_RAYS)),
    "imu": (np.dtype(np.float32), (IMU_DIM,)),
    "rays": (np.dtype(np.float32), (NUM_RAYS,)),
    "episode": (np.dtype(np.int64), ()),
    "step": (np.dtype(np.int32), ()),
}
"""Per-frame arrays of a shard: dtype and the shape of one frame."""


class ShardWarning(UserWarning):
    """A shard that cannot be read and is skipped."""


def file_crc32(path: Path) -> int:
    crc = 0
    with open(path, "rb") as f:
        while chunk := f.read(1 << 22):
            crc = zlib.crc32(chunk, crc)
    return crc


def _to_numpy(value, dtype) -> np.ndarray:
    """An owned numpy copy of an array-like or a (possibly CUDA) torch tensor."""
    if isinstance(value, torch.Tensor):
        value = value.detach().cpu().numpy()
    return np.array(value, dtype=dtype, copy=True)


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def complete_shards(root: Path) -> list[tuple[Path, dict]]:
    """(folder, parsed index.json) of every shard folder in ``root`` whose index reads, in name order."""
    found = []
    for folder in sorted(Path(root).glob("shard_*")):
        try:
            index = json.loads((folder / INDEX_FILE).read_text())
        except (OSError, ValueError):
            continue
        if isinstance(index, dict) and index.get("format") == SHARD_FORMAT:
            found.append((folder, index))
    return found


@dataclasses.dataclass
class _Piece:
    """Consecutive frames of one episode: rows appended per step, stacked when the piece is written."""

    episode: int
    first_step: int
    rows: dict[str, list[np.ndarray]] = dataclasses.field(default_factory=lambda: {"grid": [], "imu": [], "rays": []})
    arrays: dict[str, np.ndarray] | None = None

    def __len__(self) -> int:
        return len(self.arrays["grid"]) if self.arrays is not None else len(self.rows["grid"])

    def seal(self) -> _Piece:
        self.arrays = {key: np.stack(rows) for key, rows in self.rows.items()}
        self.rows = {}
        return self

    def split(self, count: int) -> tuple[_Piece, _Piece]:
        """(first ``count`` frames, the rest) of a sealed piece."""
        head = _Piece(self.episode, self.first_step, {}, {k: v[:count] for k, v in self.arrays.items()})
        tail = _Piece(self.episode, self.first_step + count, {}, {k: v[count:] for k, v in self.arrays.items()})
        return head, tail


class ShardWriter:
    """Writes the frames of N parallel worlds into shards, each world's episode pieces contiguous.

    Call ``add`` once per 50 Hz step; ``close`` (or leaving the ``with`` block) writes what is buffered.
    Each world's frames are buffered until its episode ends, or until more than ``max_buffered_frames``
    frames are buffered in all (then every open episode is cut into a piece that the next shard
    continues). Shards hold exactly ``frames_per_shard`` frames, except the last one ``close`` writes.
    A writer on a folder that already holds shards continues after the last complete one (leftover
    temporary folders of a killed writer are removed); ``frames_written`` counts the frames in
    complete shards, earlier sessions included.
    """

    def __init__(self, out_dir: Path, frames_per_shard: int = 8192, max_buffered_frames: int | None = None):
        if frames_per_shard < 1:
            raise ValueError(f"frames_per_shard must be >= 1, got {frames_per_shard}")
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.frames_per_shard = frames_per_shard
        self.max_buffered_frames = max_buffered_frames or 4 * frames_per_shard
        for stale in self.out_dir.glob(".shard_*.tmp"):
            shutil.rmtree(stale)
        shards = complete_shards(self.out_dir)
        self.frames_written = sum(int(index["frames"]) for _, index in shards)
        # numbered after every shard folder, also one whose index is unreadable: it is never overwritten
        numbers = [int(p.name[len("shard_"):]) for p in self.out_dir.glob("shard_*") if p.name[len("shard_"):].isdigit()]
        self._next_shard = max(numbers, default=-1) + 1
        self._next_episode = max((int(index["next_episode"]) for _, index in shards), default=0)
        self._open: list[_Piece] | None = None
        self._open_frames = 0
        self._ready: deque[_Piece] = deque()
        self._ready_frames = 0

    def __enter__(self) -> ShardWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def add(self, grid_m, imu, rays, episode_start) -> None:
        """One step of N worlds.

        Args:
            grid_m: (N, 30, 180) range grids, m (empty cells 3.0); stored as float16.
            imu: (N, 6) projected gravity (3) + body angular velocity (3, rad/s).
            rays: (N, 180) ground-truth rays, normalised (1.0 = 3 m).
            episode_start: (N,) bool, True where this frame is the first of a new episode. A world's
                first frame after construction or ``close`` always starts an episode.
        """
        grid = _to_numpy(grid_m, np.float16)
        imu, rays = _to_numpy(imu, np.float32), _to_numpy(rays, np.float32)
        start = _to_numpy(episode_start, bool)
        n = len(grid)
        expected = {"grid_m": (grid, (n, GRID_ELEVATION_BINS, NUM_RAYS)), "imu": (imu, (n, IMU_DIM)),
                    "rays": (rays, (n, NUM_RAYS)), "episode_start": (start, (n,))}
        for name, (value, shape) in expected.items():
            if value.shape != shape:
                raise ValueError(f"{name} must be {shape} (N worlds first), got {value.shape}")
        if self._open is not None and n != len(self._open):
            raise ValueError(f"add() got {n} worlds, earlier calls {len(self._open)}")
        if not (np.isfinite(grid).all() and np.isfinite(imu).all() and np.isfinite(rays).all()):
            raise ValueError("grid_m, imu and rays must be finite (empty grid cells hold 3.0 m)")
        if self._open is None:
            self._open = [None] * n
        for w in range(n):
            piece = self._open[w]
            if piece is None or start[w]:
                if piece is not None and len(piece):
                    self._queue(piece)
                piece = self._open[w] = _Piece(self._next_episode, 0)
                self._next_episode += 1
            piece.rows["grid"].append(grid[w])
            piece.rows["imu"].append(imu[w])
            piece.rows["rays"].append(rays[w])
        self._open_frames += n
        if self._open_frames > self.max_buffered_frames:
            self._cut_open_episodes()
        while self._ready_frames >= self.frames_per_shard:
            self._write_shard(self.frames_per_shard)

    def close(self) -> None:
        """Write every buffered frame (the last shard may be short); a later ``add`` starts new episodes."""
        if self._open is not None:
            self._cut_open_episodes()
            self._open = None
        while self._ready_frames:
            self._write_shard(min(self._ready_frames, self.frames_per_shard))

    def _queue(self, piece: _Piece) -> None:
        self._open_frames -= len(piece)
        self._ready.append(piece.seal())
        self._ready_frames += len(piece)

    def _cut_open_episodes(self) -> None:
        """Queue every world's buffered frames; its episode goes on in a new piece (same id, next step)."""
        for w, piece in enumerate(self._open):
            if piece is not None and len(piece):
                self._open[w] = _Piece(piece.episode, piece.first_step + len(piece))
                self._queue(piece)

    def _write_shard(self, count: int) -> None:
        pieces, taken = [], 0
        while taken < count:
            piece = self._ready.popleft()
            if taken + len(piece) > count:
                piece, rest = piece.split(count - taken)
                self._ready.appendleft(rest)
            pieces.append(piece)
            taken += len(piece)
        self._ready_frames -= count
        # pieces of one episode follow each other in time: stored together, each episode is one run
        by_episode: dict[int, list[_Piece]] = {}
        for piece in pieces:
            by_episode.setdefault(piece.episode, []).append(piece)
        pieces = [piece for group in by_episode.values() for piece in group]
        arrays = {key: np.concatenate([p.arrays[key] for p in pieces]) for key in ("grid", "imu", "rays")}
        arrays["episode"] = np.concatenate([np.full(len(p), p.episode, np.int64) for p in pieces])
        arrays["step"] = np.concatenate([p.first_step + np.arange(len(p), dtype=np.int32) for p in pieces])

        name = f"shard_{self._next_shard:06d}"
        tmp = self.out_dir / f".{name}.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        files = {}
        for key, array in arrays.items():
            path = tmp / f"{key}.npy"
            with open(path, "wb") as f:
                np.save(f, array)
                f.flush()
                os.fsync(f.fileno())
            files[key] = {"file": path.name, "dtype": array.dtype.str, "shape": list(array.shape),
                          "crc32": file_crc32(path)}
        index = {"format": SHARD_FORMAT, "version": SHARD_VERSION, "frames": count,
                 "first_frame": self.frames_written, "next_episode": self._next_episode, "arrays": files}
        with open(tmp / INDEX_FILE, "w") as f:
            f.write(json.dumps(index, indent=1) + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.out_dir / name)
        _fsync_dir(self.out_dir)
        self.frames_written += count
        self._next_shard += 1


class ShardError(Exception):
    """A shard that fails its checks; the message is one line naming the file and the frames."""


@dataclasses.dataclass
class _Shard:
    path: Path
    frames: int
    first_frame: int


def _check_shard(folder: Path, verify: bool) -> tuple[_Shard, np.ndarray, np.ndarray]:
    """The shard and its episode and step arrays, or ShardError when a file is missing, its CRC-32
    (``verify``), dtype, frame shape or frame count disagrees with index.json."""
    try:
        index = json.loads((folder / INDEX_FILE).read_text())
        frames, first = int(index["frames"]), int(index["first_frame"])
        files = index["arrays"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ShardError(f"{folder / INDEX_FILE}: unreadable shard index ({type(err).__name__}); shard skipped") from None
    span = f"frames {first}-{first + frames - 1}"
    loaded = {}
    for key, (dtype, frame_shape) in ARRAYS.items():
        path = folder / f"{key}.npy"
        if key not in files or not path.is_file():
            raise ShardError(f"{path}: missing; shard {span} skipped")
        if verify and file_crc32(path) != int(files[key]["crc32"]):
            raise ShardError(f"{path}: CRC-32 mismatch (corrupt or truncated); shard {span} skipped")
        try:
            array = np.load(path, mmap_mode="r")
        except (OSError, ValueError) as err:
            raise ShardError(f"{path}: unreadable ({err}); shard {span} skipped") from None
        if array.dtype != dtype or array.shape[1:] != frame_shape:
            raise ShardError(f"{path}: {array.dtype} {array.shape}, expected {dtype} (F, {frame_shape}); shard {span} skipped")
        if len(array) != frames:
            raise ShardError(f"{path}: {len(array)} frames, index says {frames}; shard {span} skipped")
        if key in ("episode", "step"):
            loaded[key] = np.array(array)
    return _Shard(folder, frames, first), loaded["episode"], loaded["step"]


class ShardDataset(Dataset):
    """The frames of every readable shard in ``root``; item i -> (grid, imu, rays):

    * grid (15, 30, 180) float32, metres / 3: frame i and up to 14 earlier frames of its episode, oldest
      first; rows before the episode's first frame are 0 (zero distance);
    * imu (15, 6) float32, same frames; rows before the first frame repeat the first frame;
    * rays (180,) float32, normalised: frame i's ground truth.

    A shard that fails its checks is skipped with a one-line ShardWarning and listed in ``skipped``
    (folder, reason); an episode cut by a skipped shard restarts after it. ``verify`` checks each
    file's CRC-32 (reads every byte once).
    """

    def __init__(self, root: Path, verify: bool = True, history: int = HISTORY_FRAMES):
        self.root, self.history = Path(root), history
        self.shards: list[_Shard] = []
        self.skipped: list[tuple[Path, str]] = []
        episodes, steps = [], []
        for folder in sorted(self.root.glob("shard_*")):
            try:
                shard, episode, step = _check_shard(folder, verify)
            except ShardError as err:
                warnings.warn(str(err), ShardWarning, stacklevel=2)
                self.skipped.append((folder, str(err)))
                continue
            self.shards.append(shard)
            episodes.append(episode)
            steps.append(step)
        if not self.shards:
            raise ReasanError(f"no readable shards in {str(self.root)!r}"
                              f"{f' ({len(self.skipped)} skipped)' if self.skipped else ''}; collect data first")
        self._offsets = np.cumsum([0] + [s.frames for s in self.shards])
        episode, step = np.concatenate(episodes), np.concatenate(steps)
        # Stable sort by episode lists each episode's frames in time order; a frame's history is the run
        # of sorted positions before it with the same episode and consecutive steps.
        self._order = np.argsort(episode, kind="stable")
        ep_sorted, step_sorted = episode[self._order], step[self._order]
        positions = np.arange(len(episode))
        new_run = np.ones(len(episode), bool)
        new_run[1:] = (ep_sorted[1:] != ep_sorted[:-1]) | (step_sorted[1:] != step_sorted[:-1] + 1)
        run_start = np.maximum.accumulate(np.where(new_run, positions, 0))
        self._rank = np.empty_like(self._order)
        self._rank[self._order] = positions
        self._earlier = np.minimum(positions - run_start, history - 1).astype(np.int16)[self._rank]
        """Per frame: how many earlier frames of its episode are in the history (0-14)."""
        self._maps: dict[int, dict[str, np.ndarray]] = {}

    def __len__(self) -> int:
        return int(self._offsets[-1])

    def __getstate__(self) -> dict:
        # DataLoader workers open their own memory maps
        return {**self.__dict__, "_maps": {}}

    def _arrays(self, shard: int) -> dict[str, np.ndarray]:
        if shard not in self._maps:
            folder = self.shards[shard].path
            self._maps[shard] = {key: np.load(folder / f"{key}.npy", mmap_mode="r") for key in ("grid", "imu", "rays")}
        return self._maps[shard]

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        i = int(i)
        if not 0 <= i < len(self):
            raise IndexError(f"frame {i} out of range for {len(self)} frames")
        p, earlier = self._rank[i], int(self._earlier[i])
        frames = self._order[p - earlier:p + 1]  # ascending: pieces of an episode are written in time order
        n = len(frames)
        grid = np.zeros((self.history, GRID_ELEVATION_BINS, NUM_RAYS), np.float32)
        imu = np.empty((self.history, IMU_DIM), np.float32)
        shard_of = np.searchsorted(self._offsets, frames, side="right") - 1
        row = self.history - n
        for shard in np.unique(shard_of):
            local = frames[shard_of == shard] - self._offsets[shard]
            rows = slice(local[0], local[-1] + 1) if local[-1] - local[0] + 1 == len(local) else local
            arrays = self._arrays(int(shard))
            grid[row:row + len(local)] = arrays["grid"][rows]
            imu[row:row + len(local)] = arrays["imu"][rows]
            row += len(local)
        grid /= GRID_RANGE_M
        imu[:self.history - n] = imu[self.history - n]
        shard = int(shard_of[-1])
        rays = np.array(self._arrays(shard)["rays"][frames[-1] - self._offsets[shard]])
        return torch.from_numpy(grid), torch.from_numpy(imu), torch.from_numpy(rays)
