"""Obstacle layouts: per-world padded sets of vertical primitives, and the training scene generators.

Every generator is seeded (numpy Generator from `seed`) and returns torch tensors on CPU; call
`layout.to(device)` to move them. Coordinates are in each world's own frame (metres, x/y on the ground, the
sim adds its per-env origin); the robot spawns at (0, 0) unless a generator returns spawn points.

Slot order convention: static obstacles first (active ones compacted to the front of the static block, the
rest padded with kind -1), then the dynamic slots, which occupy the same trailing slot indices in every world
and carry dynamic=True whether active or not; an inactive dynamic slot has kind -1. Active = kind >= 0.
Padded slots have zero centre, extents, yaw and height.

Generators (K = static slots + dynamic slots; static slots = `max_static` when given, else the largest
per-world static count of the batch):
  softchase_static  5 x 5 composite box clusters on a 9 x 9 m tile (static only)
  scatter           1.25 m grid of partial pillar walls + up to 9 dynamic slots
  maze_layout       one 40 x 40 perfect maze of 1.75 m cells per world + spawn/goal
The evaluation scenes (scasparse, scadense, dymaze, hold) are in reasan.scene.eval_scenes; scene files name
either kind through reasan.scene.generators.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Sequence

import numpy as np
import torch

from reasan.scene import maze as mz

CYLINDER = 0
BOX = 1
UNUSED = -1

DYNAMIC_SHAPES = ((CYLINDER, 0.2), (CYLINDER, 0.3), (BOX, 0.2), (BOX, 0.25))
"""Dynamic obstacle shapes (kind, half extent m): cylinder r 0.2, cylinder r 0.3, box 0.4 x 0.4, box 0.5 x 0.5."""
DYNAMIC_HEIGHT_M = 1.5

_SDF_CHUNK_ELEMS = 1 << 22  # points x obstacles per chunk in signed_distance (bounds temporary memory)


@dataclass
class ObstacleLayout:
    """Per-world padded set of vertical primitives standing on the ground (bottom at z = 0), batched over worlds.

    N = num_worlds, K = max_obstacles (slots per world).
      kind          (N, K) int8     0 = cylinder, 1 = box, -1 = unused slot
      center_xy_m   (N, K, 2) float32  footprint centre (x, y) in the world's frame, m
      half_extent_m (N, K, 2) float32  cylinder: (radius, radius); box: half sizes along its own x / y, m
      yaw_rad       (N, K) float32  box rotation about +z (its own x axis from world x), rad; 0 for cylinders
      height_m      (N, K) float32  full height, m
      dynamic       (N, K) bool     slot belongs to a moving obstacle (moved by the dynamic-obstacle code)
    """

    kind: torch.Tensor
    center_xy_m: torch.Tensor
    half_extent_m: torch.Tensor
    yaw_rad: torch.Tensor
    height_m: torch.Tensor
    dynamic: torch.Tensor

    def __post_init__(self):
        n, k = self.kind.shape
        expect = {"kind": ((n, k), torch.int8), "center_xy_m": ((n, k, 2), torch.float32),
                  "half_extent_m": ((n, k, 2), torch.float32), "yaw_rad": ((n, k), torch.float32),
                  "height_m": ((n, k), torch.float32), "dynamic": ((n, k), torch.bool)}
        for name, (shape, dtype) in expect.items():
            t = getattr(self, name)
            if tuple(t.shape) != shape or t.dtype != dtype:
                raise ValueError(f"ObstacleLayout.{name}: expected {shape} {dtype}, got {tuple(t.shape)} {t.dtype}")

    @property
    def num_worlds(self) -> int:
        return self.kind.shape[0]

    @property
    def max_obstacles(self) -> int:
        return self.kind.shape[1]

    @property
    def device(self) -> torch.device:
        return self.kind.device

    @property
    def active(self) -> torch.Tensor:
        """(N, K) bool: slot holds an obstacle (kind >= 0)."""
        return self.kind >= 0

    def to(self, device: torch.device | str) -> "ObstacleLayout":
        """A copy with every tensor on `device`."""
        return ObstacleLayout(**{f.name: getattr(self, f.name).to(device) for f in fields(self)})

    def select(self, world_ids: torch.Tensor | Sequence[int]) -> "ObstacleLayout":
        """The layouts of the given worlds (new batch of len(world_ids) worlds)."""
        ids = torch.as_tensor(world_ids, dtype=torch.long, device=self.device)
        return ObstacleLayout(**{f.name: getattr(self, f.name)[ids] for f in fields(self)})

    @staticmethod
    def empty(num_worlds: int, max_obstacles: int, dynamic: bool = False) -> "ObstacleLayout":
        """All slots unused (kind -1); `dynamic` sets the slot flag."""
        n, k = num_worlds, max_obstacles
        return ObstacleLayout(
            kind=torch.full((n, k), UNUSED, dtype=torch.int8),
            center_xy_m=torch.zeros(n, k, 2), half_extent_m=torch.zeros(n, k, 2),
            yaw_rad=torch.zeros(n, k), height_m=torch.zeros(n, k),
            dynamic=torch.full((n, k), bool(dynamic)))

    @staticmethod
    def cat_slots(layouts: Sequence["ObstacleLayout"]) -> "ObstacleLayout":
        """Concatenate layouts of the same worlds along the slot axis (K adds up)."""
        return ObstacleLayout(**{f.name: torch.cat([getattr(lay, f.name) for lay in layouts], dim=1)
                                 for f in fields(ObstacleLayout)})

    @staticmethod
    def cat_worlds(layouts: Sequence["ObstacleLayout"]) -> "ObstacleLayout":
        """Concatenate layouts of the same slot count along the world axis (N adds up)."""
        return ObstacleLayout(**{f.name: torch.cat([getattr(lay, f.name) for lay in layouts], dim=0)
                                 for f in fields(ObstacleLayout)})

    @staticmethod
    def from_numpy(kind, center_xy_m, half_extent_m, yaw_rad, height_m, dynamic) -> "ObstacleLayout":
        return ObstacleLayout(
            kind=torch.as_tensor(np.asarray(kind), dtype=torch.int8),
            center_xy_m=torch.as_tensor(np.asarray(center_xy_m, dtype=np.float32)),
            half_extent_m=torch.as_tensor(np.asarray(half_extent_m, dtype=np.float32)),
            yaw_rad=torch.as_tensor(np.asarray(yaw_rad, dtype=np.float32)),
            height_m=torch.as_tensor(np.asarray(height_m, dtype=np.float32)),
            dynamic=torch.as_tensor(np.asarray(dynamic, dtype=bool)))

    def signed_distance(self, points_xy: torch.Tensor, include_dynamic: bool = True) -> torch.Tensor:
        """(N, M) signed 2-D distance, m, from points (N, M, 2) (or (M, 2) shared) to the nearest active footprint.

        Negative inside a footprint; +inf where a world has no (selected) active obstacle. Boxes respect yaw.
        """
        pts = torch.as_tensor(points_xy, dtype=torch.float32, device=self.device)
        if pts.ndim == 2:
            pts = pts.expand(self.num_worlds, -1, -1)
        n, m, _ = pts.shape
        if n != self.num_worlds:
            raise ValueError(f"points for {n} worlds, layout has {self.num_worlds}")
        use = self.active if include_dynamic else self.active & ~self.dynamic
        out = torch.full((n, m), math.inf, device=self.device)
        k = self.max_obstacles
        if k == 0 or m == 0:
            return out
        is_box = (self.kind == BOX)[:, None, :]
        c, s = torch.cos(self.yaw_rad)[:, None, :], torch.sin(self.yaw_rad)[:, None, :]
        hx, hy = self.half_extent_m[:, None, :, 0], self.half_extent_m[:, None, :, 1]
        cx, cy = self.center_xy_m[:, None, :, 0], self.center_xy_m[:, None, :, 1]
        step = max(1, _SDF_CHUNK_ELEMS // max(1, n * k))
        for a in range(0, m, step):
            p = pts[:, a:a + step]
            sd = footprint_distance(p[..., 0:1] - cx, p[..., 1:2] - cy, is_box, c, s, hx, hy)  # (N, m', K)
            sd = torch.where(use[:, None, :], sd, torch.full_like(sd, math.inf))
            out[:, a:a + step] = sd.min(dim=-1).values
        return out

    def occupied(self, points_xy: torch.Tensor, inflate_m: float = 0.0, include_dynamic: bool = True) -> torch.Tensor:
        """(N, M) bool: point (N, M, 2) m lies inside an active footprint grown by inflate_m (Minkowski sum with a
        disc, so inflated box corners are rounded); the boundary counts as inside."""
        return self.signed_distance(points_xy, include_dynamic=include_dynamic) <= inflate_m

    def footprint_gaps(self, xy: torch.Tensor) -> torch.Tensor:
        """(N, K) distance, m, from each world's point xy (N, 2) to every slot's footprint (negative inside;
        +inf for unused slots)."""
        d = xy[:, None, :] - self.center_xy_m
        gap = footprint_distance(d[..., 0], d[..., 1], self.kind == BOX, torch.cos(self.yaw_rad),
                                 torch.sin(self.yaw_rad), self.half_extent_m[..., 0], self.half_extent_m[..., 1])
        return torch.where(self.active, gap, torch.full_like(gap, math.inf))

    def nearest(self, xy: torch.Tensor, k: int) -> torch.Tensor:
        """Slot indices (N, min(k, K)) of each world's obstacles whose bounding circle is nearest to xy (N, 2)
        (cheaper than footprint_gaps; used to cull before ray casting)."""
        k = min(k, self.max_obstacles)
        half = self.half_extent_m
        radius = torch.where(self.kind == BOX, half.norm(dim=-1), half[..., 0])
        gap = (self.center_xy_m - xy[:, None, :]).norm(dim=-1) - radius
        gap = torch.where(self.active, gap, torch.full_like(gap, math.inf))
        return gap.topk(k, dim=1, largest=False).indices

    def take(self, idx: torch.Tensor) -> "ObstacleLayout":
        """The slots idx (N, k) of each world as a k-slot layout."""
        return ObstacleLayout(**{f.name: take_rows(getattr(self, f.name), idx) for f in fields(self)})


def footprint_distance(dx, dy, is_box, cos_yaw, sin_yaw, half_x_m, half_y_m) -> torch.Tensor:
    """Signed 2-D distance, m, of offsets (dx, dy) from footprint centres to the footprints (box: half sizes along
    its yawed axes; cylinder: radius half_x_m); negative inside. All arguments broadcast."""
    qx = (cos_yaw * dx + sin_yaw * dy).abs() - half_x_m
    qy = (-sin_yaw * dx + cos_yaw * dy).abs() - half_y_m
    box = torch.hypot(qx.clamp(min=0), qy.clamp(min=0)) + torch.maximum(qx, qy).clamp(max=0)
    return torch.where(is_box, box, torch.hypot(dx, dy) - half_x_m)


def take_rows(t: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """t (N, K, ...) rows idx (N, k) -> (N, k, ...)."""
    view = idx.view(*idx.shape, *([1] * (t.ndim - 2))).expand(*idx.shape, *t.shape[2:])
    return torch.gather(t, 1, view)


# ----------------------------------------------------------------------------------------------------------------
# packing helpers


def _pack(num_worlds: int, world: np.ndarray, kind: np.ndarray, center: np.ndarray, half: np.ndarray,
          yaw: np.ndarray, height: np.ndarray, max_static: int | None,
          rng: np.random.Generator | None = None) -> ObstacleLayout:
    """Static layout from a flat item list (world index per item): items packed to the front of each world.

    K = max_static or the largest per-world count; with max_static and too many items the extras are dropped
    (a random subset when rng is given, else the last ones).
    """
    world = np.asarray(world, dtype=np.int64)
    order = rng.permutation(world.size) if rng is not None else np.arange(world.size)
    order = order[np.argsort(world[order], kind="stable")]
    w = world[order]
    counts = np.bincount(w, minlength=num_worlds)
    k = int(counts.max(initial=0)) if max_static is None else int(max_static)
    offsets = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.arange(w.size) - offsets[w]
    keep = slot < k
    w, slot, order = w[keep], slot[keep], order[keep]
    kd = np.full((num_worlds, k), UNUSED, dtype=np.int8)
    ce = np.zeros((num_worlds, k, 2), np.float32)
    he = np.zeros((num_worlds, k, 2), np.float32)
    ya = np.zeros((num_worlds, k), np.float32)
    hi = np.zeros((num_worlds, k), np.float32)
    kd[w, slot] = np.asarray(kind)[order]
    ce[w, slot] = np.asarray(center)[order]
    he[w, slot] = np.asarray(half)[order]
    ya[w, slot] = np.asarray(yaw)[order]
    hi[w, slot] = np.asarray(height)[order]
    return ObstacleLayout.from_numpy(kd, ce, he, ya, hi, np.zeros((num_worlds, k), bool))


def _pack_mask(active: np.ndarray, kind, center, half, yaw, height, max_static: int | None,
               rng: np.random.Generator | None = None) -> ObstacleLayout:
    """Static layout from dense per-world candidate arrays (N, S, ...) and an (N, S) active mask."""
    w, s = np.nonzero(active)
    kind = np.broadcast_to(np.asarray(kind), active.shape)
    return _pack(active.shape[0], w, kind[w, s], center[w, s], half[w, s], yaw[w, s], height[w, s],
                 max_static, rng)


def _dynamic_slots(num_active: np.ndarray, positions_xy: np.ndarray, rng: np.random.Generator) -> ObstacleLayout:
    """Dynamic slot block (N, D): slot d < num_active[n] holds a random DYNAMIC_SHAPES obstacle at positions_xy[n, d];
    the rest are kind -1. Box yaw U(-pi, pi). All D slots carry dynamic=True."""
    n, d = positions_xy.shape[:2]
    shape = rng.integers(0, len(DYNAMIC_SHAPES), size=(n, d))
    table = np.array(DYNAMIC_SHAPES, dtype=np.float64)
    kind = table[shape, 0].astype(np.int8)
    half = np.repeat(table[shape, 1][..., None], 2, axis=-1)
    yaw = np.where(kind == BOX, rng.uniform(-math.pi, math.pi, size=(n, d)), 0.0)
    on = np.arange(d)[None, :] < np.asarray(num_active)[:, None]
    return ObstacleLayout.from_numpy(
        np.where(on, kind, UNUSED), np.where(on[..., None], positions_xy, 0.0), np.where(on[..., None], half, 0.0),
        np.where(on, yaw, 0.0), np.where(on, DYNAMIC_HEIGHT_M, 0.0), np.ones((n, d), bool))


def _dynamic_radius(layout: ObstacleLayout) -> np.ndarray:
    """Circumradius (N, K) of each slot's footprint, m."""
    half = layout.half_extent_m.numpy()
    box = layout.kind.numpy() == BOX
    return np.where(box, np.hypot(half[..., 0], half[..., 1]), half[..., 0])


def _box_surface_distance(p_xy: np.ndarray, center: np.ndarray, half: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Signed distance (...) from points (..., 2) to yawed boxes (..., 2)/(...), m (numpy, broadcasting)."""
    d = p_xy - center
    c, s = np.cos(yaw), np.sin(yaw)
    qx = np.abs(c * d[..., 0] + s * d[..., 1]) - half[..., 0]
    qy = np.abs(-s * d[..., 0] + c * d[..., 1]) - half[..., 1]
    return np.hypot(np.maximum(qx, 0), np.maximum(qy, 0)) + np.minimum(np.maximum(qx, qy), 0)


# ----------------------------------------------------------------------------------------------------------------
# SoftChase: composite static obstacles on a 9 x 9 m tile

# Composite patterns on a unit pitch grid, 4 box positions each (unused ones flagged by the count).
_PATTERNS = {
    "row3": ([(0, 0), (1, 0), (2, 0), (0, 0)], 3),
    "row4": ([(0, 0), (1, 0), (2, 0), (3, 0)], 4),
    "L3": ([(0, 0), (1, 0), (0, 1), (0, 0)], 3),
    "L4": ([(0, 0), (1, 0), (2, 0), (0, 1)], 4),
    "2x2": ([(0, 0), (1, 0), (0, 1), (1, 1)], 4),
    "T": ([(0, 0), (1, 0), (2, 0), (1, 1)], 4),
}
# Pattern families drawn uniformly (row / L / 2x2 / T), then 3 or 4 boxes for row and L.
_FAMILIES = (("row3", "row4"), ("L3", "L4"), ("2x2", "2x2"), ("T", "T"))


def _pattern_tables() -> tuple[np.ndarray, np.ndarray]:
    """(positions (P, 4, 2) centred on the used boxes' centroid, used mask (P, 4)) for the _PATTERNS order."""
    pos, used = [], []
    for cells, count in _PATTERNS.values():
        p = np.array(cells, dtype=np.float64)
        mask = np.arange(4) < count
        pos.append(p - p[mask].mean(axis=0))
        used.append(mask)
    return np.stack(pos), np.stack(used)


def softchase_static(
    num_worlds: int,
    seed: int,
    tile_m: float = 9.0,
    grid: int = 5,
    cell_m: float = 1.8,
    jitter_m: float = 0.75,
    base_edge_m: tuple[float, float] = (0.1, 0.3),
    edge_scale: tuple[float, float] = (0.8, 1.2),
    height_m: tuple[float, float] = (0.5, 1.5),
    pitch_factor: float = 1.1,
    spawn_clear_m: float = 0.9,
    max_static: int | None = None,
) -> ObstacleLayout:
    """SoftChase tile: a grid x grid array of composite static obstacles per world, centred on the origin.

    Composite centres sit on a grid of cell_m spacing (5 x 5 at 1.8 m covers the 9 x 9 m tile, tile_m is the
    tile edge the grid must fit in) plus U(+-jitter_m) per axis, with a random rotation U(-pi, pi). A composite
    is 3-4 square boxes in a row / L / 2x2 / T pattern (family uniform; row and L take 3 or 4 boxes):
    base edge b ~ U(base_edge_m), each box edge b * U(edge_scale), height U(height_m) per box, boxes on a
    pitch of pitch_factor * b, all boxes yawed with the composite. Composites with any box footprint within
    spawn_clear_m of the origin (the robot spawn) are dropped. Static only: K <= grid*grid*4. Outer composites
    may poke up to ~0.5 m past the tile edge (grid corner 3.6 m + jitter 0.75 m + composite half size).
    """
    if (grid - 1) * cell_m > tile_m:
        raise ValueError(f"a {grid} x {grid} grid at {cell_m} m spacing does not fit a {tile_m} m tile")
    rng = np.random.default_rng(seed)
    n, g = int(num_worlds), grid * grid
    ticks = (np.arange(grid) - (grid - 1) / 2) * cell_m
    gx, gy = np.meshgrid(ticks, ticks)
    base_xy = np.stack([gx.ravel(), gy.ravel()], axis=-1)  # (G, 2)
    center = base_xy[None] + rng.uniform(-jitter_m, jitter_m, size=(n, g, 2))
    rot = rng.uniform(-math.pi, math.pi, size=(n, g))
    names = list(_PATTERNS)
    family_table = np.array([[names.index(name) for name in fam] for fam in _FAMILIES])  # (families, 2)
    family = rng.integers(0, len(_FAMILIES), size=(n, g))
    four = rng.integers(0, 2, size=(n, g))
    pattern = family_table[family, four]
    pos_table, used_table = _pattern_tables()
    base = rng.uniform(*base_edge_m, size=(n, g))
    edge = base[..., None] * rng.uniform(*edge_scale, size=(n, g, 4))
    height = rng.uniform(*height_m, size=(n, g, 4))
    local = pos_table[pattern] * (pitch_factor * base)[..., None, None]  # (N, G, 4, 2)
    c, s = np.cos(rot)[..., None], np.sin(rot)[..., None]
    box_xy = center[:, :, None, :] + np.stack([c * local[..., 0] - s * local[..., 1],
                                               s * local[..., 0] + c * local[..., 1]], axis=-1)
    half = np.repeat((0.5 * edge)[..., None], 2, axis=-1)
    yaw = np.repeat(rot[..., None], 4, axis=-1)
    used = used_table[pattern]
    near = _box_surface_distance(np.zeros(2), box_xy, half, yaw) < spawn_clear_m
    keep = used & ~(near & used).any(axis=-1, keepdims=True)
    flat = lambda a: a.reshape(n, g * 4, *a.shape[3:])  # noqa: E731
    return _pack_mask(flat(keep), BOX, flat(box_xy), flat(half), flat(yaw), flat(height), max_static)


# ----------------------------------------------------------------------------------------------------------------
# Scatter: partial pillar walls on a 1.25 m grid + dynamic slots


def _grid_cells(area_m: float, cell_m: float) -> int:
    """Odd number of cells per side closest to area_m / cell_m (so the origin is a cell centre)."""
    k = max(1, int(round(area_m / cell_m)))
    return k if k % 2 == 1 else k + 1


def scatter(
    num_worlds: int,
    seed: int,
    cell_m: float = 1.25,
    area_m: float = 11.25,
    num_dynamic_max: int = 9,
    num_dynamic_min: int = 0,
    wall_prob: float = 0.3,
    sub_blocks: int = 4,
    pillars_per_wall: tuple[int, int] = (1, 3),
    pillar_edge_m: tuple[float, float] = (0.2, 0.3),
    pillar_height_m: tuple[float, float] = (0.5, 1.5),
    spawn_clear_m: float = 0.4,
    dynamic_clear_m: float = 1.5,
    max_static: int | None = None,
) -> ObstacleLayout:
    """Scatter scene for the safety shield: a cell_m grid of partial pillar walls around the spawn, + dynamic slots.

    The grid has an odd number of cells per side (area_m / cell_m rounded, 9 x 9 cells = 11.25 m by default) and
    is centred on the origin, which is thus a cell centre. Each cell edge (borders included) carries a wall with
    probability wall_prob; a wall splits its edge into `sub_blocks` equal sub-blocks and puts a square pillar
    (edge U(pillar_edge_m), height U(pillar_height_m), yaw 0) centred in 1-3 of them chosen at random, so every
    wall leaves at least one gap. Pillars within spawn_clear_m of the origin are dropped.

    Dynamic slots: num_dynamic_max trailing slots, U{num_dynamic_min..num_dynamic_max} of them active, each a
    random DYNAMIC_SHAPES obstacle (height 1.5 m) at the centre of a distinct random grid cell whose centre is
    at least dynamic_clear_m from the origin (cell centres are free of pillars by construction).
    """
    if sub_blocks * pillar_edge_m[1] > cell_m + 1e-9 or pillars_per_wall[1] >= sub_blocks:
        raise ValueError("pillars must fit their sub-blocks and leave at least one gap per wall")
    rng = np.random.default_rng(seed)
    n = int(num_worlds)
    cells = _grid_cells(area_m, cell_m)
    lo = -0.5 * cells * cell_m
    # Edge segments: horizontal edges at y = lo + r*cell (r in 0..cells) for columns c; vertical ones transposed.
    r, c = np.meshgrid(np.arange(cells + 1), np.arange(cells), indexing="ij")
    h_start = np.stack([lo + c * cell_m, lo + r * cell_m], axis=-1).reshape(-1, 2)
    h_dir = np.tile([1.0, 0.0], (h_start.shape[0], 1))
    v_start = h_start[:, ::-1].copy()
    v_dir = h_dir[:, ::-1].copy()
    start = np.concatenate([h_start, v_start])  # (E, 2)
    along = np.concatenate([h_dir, v_dir])
    e = start.shape[0]
    wall_on = rng.random((n, e)) < wall_prob
    count = rng.integers(pillars_per_wall[0], pillars_per_wall[1] + 1, size=(n, e))
    rank = np.argsort(rng.random((n, e, sub_blocks)), axis=-1).argsort(axis=-1)
    chosen = wall_on[..., None] & (rank < count[..., None])  # (N, E, S)
    frac = (np.arange(sub_blocks) + 0.5) / sub_blocks
    pillar_xy = start[None, :, None, :] + (frac[:, None] * cell_m) * along[None, :, None, :]
    pillar_xy = np.broadcast_to(pillar_xy, (n, e, sub_blocks, 2))
    edge = rng.uniform(*pillar_edge_m, size=(n, e, sub_blocks))
    half = np.repeat((0.5 * edge)[..., None], 2, axis=-1)
    height = rng.uniform(*pillar_height_m, size=(n, e, sub_blocks))
    near = _box_surface_distance(np.zeros(2), pillar_xy, half, np.zeros_like(edge)) < spawn_clear_m
    keep = chosen & ~near
    flat = lambda a: a.reshape(n, e * sub_blocks, *a.shape[3:])  # noqa: E731
    static = _pack_mask(flat(keep), BOX, flat(pillar_xy), flat(half), np.zeros((n, e * sub_blocks)),
                        flat(height), max_static, rng)
    # Dynamic slots at distinct cell centres away from the spawn.
    ticks = lo + (np.arange(cells) + 0.5) * cell_m
    cx, cy = np.meshgrid(ticks, ticks)
    centres = np.stack([cx.ravel(), cy.ravel()], axis=-1)
    allowed = np.hypot(centres[:, 0], centres[:, 1]) >= dynamic_clear_m
    d = int(num_dynamic_max)
    if d > allowed.sum():
        raise ValueError(f"{d} dynamic slots but only {allowed.sum()} grid cells clear of the spawn")
    keys = np.where(allowed[None], rng.random((n, centres.shape[0])), 2.0)
    pick = np.argsort(keys, axis=1)[:, :d]
    num_active = rng.integers(num_dynamic_min, d + 1, size=n)
    dyn = _dynamic_slots(num_active, centres[pick], rng)
    return ObstacleLayout.cat_slots([static, dyn])


# ----------------------------------------------------------------------------------------------------------------
# Maze


def _maze_walls(num_worlds: int, rng: np.random.Generator, rows: int, cols: int, cell_m: float,
                wall_thickness_m: float, wall_height_m: float, max_static: int | None):
    """One perfect maze per world centred on the origin, as wall boxes: (layout, h_walls, v_walls, origin)."""
    h, v = mz.perfect_mazes(num_worlds, rows, cols, rng)
    origin = np.array([-0.5 * cols * cell_m, -0.5 * rows * cell_m])
    idx, center, half = mz.maze_wall_boxes(h, v, cell_m, wall_thickness_m, origin)
    m = idx.size
    layout = _pack(num_worlds, idx, np.full(m, BOX), center, half, np.zeros(m), np.full(m, wall_height_m),
                   max_static)
    if max_static is not None and np.bincount(idx, minlength=num_worlds).max(initial=0) > max_static:
        raise ValueError(f"a maze needs more than max_static={max_static} wall boxes")
    return layout, h, v, origin


def _maze_scene(num_worlds: int, rng: np.random.Generator, rows: int, cols: int, cell_m: float,
                wall_thickness_m: float, wall_height_m: float, min_path_cells: int, max_path_cells: int,
                max_static: int | None):
    layout, h, v, origin = _maze_walls(num_worlds, rng, rows, cols, cell_m, wall_thickness_m, wall_height_m,
                                       max_static)
    spawn_cell, goal_cell = mz.sample_spawn_goals(h, v, rng, min_path_cells, max_path_cells)
    return layout, h, v, origin, spawn_cell, goal_cell


def maze_layout(
    num_worlds: int,
    seed: int,
    rows: int = mz.DEFAULT_ROWS,
    cols: int = mz.DEFAULT_COLS,
    cell_m: float = mz.DEFAULT_CELL_M,
    wall_thickness_m: float = mz.DEFAULT_WALL_THICKNESS_M,
    wall_height_m: float = mz.DEFAULT_WALL_HEIGHT_M,
    min_path_cells: int = mz.DEFAULT_MIN_PATH_CELLS,
    max_path_cells: int = mz.DEFAULT_MAX_PATH_CELLS,
    max_static: int | None = None,
) -> tuple[ObstacleLayout, torch.Tensor, torch.Tensor, list[mz.Walls]]:
    """One perfect maze per world (rows x cols cells of cell_m), centred on the world origin.

    Walls become merged yaw-0 boxes (thickness wall_thickness_m, height wall_height_m; about 770 boxes for a
    40 x 40 maze). Spawn and goal are cell centres whose maze path length is in [min_path_cells,
    max_path_cells]. The maze's lower-left corner is (-cols*cell_m/2, -rows*cell_m/2).
    Returns (layout, spawn_xy (N, 2) m, goal_xy (N, 2) m, [(h_walls, v_walls)] per world).
    """
    rng = np.random.default_rng(seed)
    layout, h, v, origin, s, g = _maze_scene(num_worlds, rng, rows, cols, cell_m, wall_thickness_m,
                                             wall_height_m, min_path_cells, max_path_cells, max_static)
    spawn = torch.as_tensor(mz.cell_center_xy(s, cell_m, origin), dtype=torch.float32)
    goal = torch.as_tensor(mz.cell_center_xy(g, cell_m, origin), dtype=torch.float32)
    return layout, spawn, goal, [(h[i], v[i]) for i in range(num_worlds)]


def maze_tiles(num_worlds: int, seed: int, rows: int = 5, cols: int = 5, cell_m: float = mz.DEFAULT_CELL_M,
               wall_thickness_m: float = mz.DEFAULT_WALL_THICKNESS_M, wall_height_m: float = mz.DEFAULT_WALL_HEIGHT_M,
               max_static: int | None = None) -> ObstacleLayout:
    """Small perfect mazes (rows x cols cells, odd counts) centred on the origin, so a robot spawned there stands in
    the middle cell: corridors and corners for a shield trained among SoftChase tiles' small composites."""
    if rows % 2 == 0 or cols % 2 == 0:
        raise ValueError(f"maze tiles need odd rows and cols (the origin at a cell centre), got {rows} x {cols}")
    return _maze_walls(num_worlds, np.random.default_rng(seed), rows, cols, cell_m, wall_thickness_m, wall_height_m,
                       max_static)[0]


def maze_origin_xy(rows: int = mz.DEFAULT_ROWS, cols: int = mz.DEFAULT_COLS,
                   cell_m: float = mz.DEFAULT_CELL_M) -> tuple[float, float]:
    """Lower-left corner (m) of the mazes of maze_layout / dymaze (for GuidanceField.for_maze)."""
    return (-0.5 * cols * cell_m, -0.5 * rows * cell_m)

