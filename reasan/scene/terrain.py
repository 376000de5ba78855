"""Terrain for locomotion: a grid of tiles in one MuJoCo height field, shared by every world.

The field is a height grid (numpy, metres) over ``num_rows`` x ``num_cols`` square tiles, centred on the
world origin: tile rows run along +y and are difficulty levels (row 0 easiest, the last row hardest), columns
along +x are independent draws of the same difficulty. A robot spawns at a tile centre; since every world is
its own physics instance of one MjModel, any number of robots can share a tile without touching each other.

Kinds (every non-flat kind carries the rough noise; heights are never below zero, so the model's floor plane
at z = 0 stays under the whole field and continues it beyond its edges):
- rough: U(0, a) per grid node, the amplitude a growing from ``roughness_m[0]`` (row 0) to ``roughness_m[1]``;
- slopes: a pyramid rising from the tile edges (height 0) to a flat centre platform, slope from ``slope_rad``;
- steps: the same pyramid as concentric stairs of ``step_width_m`` treads and risers from ``step_height_m``.
A height field interpolates linearly between nodes, so a riser is a ramp one cell wide, not a vertical wall.

Coordinates: node (r, c) lies at x = -num_cols * tile / 2 + c * cell, y = -num_rows * tile / 2 + r * cell;
MuJoCo's hfield stores row r (along y) of ncol values (along x), the same order.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from reasan.errors import ReasanError
from reasan.robots.go2 import go2

TERRAIN_KINDS = ("flat", "rough", "slopes", "steps")
MAX_ROUGHNESS_M = 0.10
"""Largest noise amplitude accepted: beyond it the ground is rubble, not rough ground for a 2.2 cm foot."""
MAX_SLOPE_RAD = 0.5
MAX_STEP_HEIGHT_M = 0.20
MAX_NODES = 16_000_000
"""Largest height grid (64 MB of float32): a bigger one is a unit slip, not a terrain."""
FIELD_BASE_M = 0.1
"""Depth of the height field's solid below z = 0 (MuJoCo's hfield base)."""
FOOTPRINT_RADIUS_M = 0.35
"""Half the side of the square around a tile centre whose highest node sets the spawn height (Go2 feet at
+-0.19 m x, +-0.14 m y plus the foot radius)."""
GEOM_NAME = "terrain"


@dataclass
class TerrainCfg:
    kind: str = "rough"
    """flat (no height field: the model's plane), rough, slopes or steps."""
    roughness_m: tuple[float, float] = (0.01, 0.03)
    """Noise amplitude (heights U(0, a)) of the easiest and the hardest row; the release trains on heights in
    0.01-0.03 m, an amplitude of 2 cm, on every row."""
    slope_rad: tuple[float, float] = (0.0, 0.2)
    """slopes: pyramid slope of the easiest and the hardest row."""
    step_height_m: tuple[float, float] = (0.02, 0.08)
    """steps: riser height of the easiest and the hardest row."""
    step_width_m: float = 0.5
    platform_size_m: float = 1.0
    """Side of the flat square at each slopes/steps tile centre, where robots spawn."""
    tile_size_m: float = 8.0
    num_rows: int = 10
    """Difficulty rows (the loco curriculum's levels map onto them)."""
    num_cols: int = 20
    cell_size_m: float = 0.1
    """Grid spacing of the height field (the release's horizontal scale)."""
    seed: int = 0


@dataclass(frozen=True)
class TerrainField:
    """A generated terrain: ``heights_m`` (nrow, ncol) float32 node heights, ``spawn_height_m`` (num_rows,
    num_cols) the ground height a robot spawned at each tile centre stands on, ``tile_centers_xy_m``
    (num_rows, num_cols, 2) world xy of the tile centres, ``difficulty`` (num_rows,) in [0, 1]."""

    cfg: TerrainCfg
    heights_m: np.ndarray
    spawn_height_m: np.ndarray
    tile_centers_xy_m: np.ndarray
    difficulty: np.ndarray

    @property
    def half_extent_m(self) -> tuple[float, float]:
        """Half the field's size along x and y."""
        return self.cfg.num_cols * self.cfg.tile_size_m / 2.0, self.cfg.num_rows * self.cfg.tile_size_m / 2.0


def _check_range(name: str, value, low: float, high: float, unit: str) -> None:
    lo, hi = value
    if not (low <= lo <= hi <= high):
        raise ReasanError(f"{name}={tuple(value)} is out of range; use {low:g} <= low <= high <= {high:g} {unit}")


def check_terrain_cfg(cfg: TerrainCfg, prefix: str = "terrain") -> None:
    """Raise a one-line ReasanError naming the first bad field of cfg (as ``<prefix>.<field>``) and the fix."""
    if cfg.kind not in TERRAIN_KINDS:
        raise ReasanError(f"{prefix}.kind={cfg.kind!r} is unknown; use one of {', '.join(TERRAIN_KINDS)}")
    _check_range(f"{prefix}.roughness_m", cfg.roughness_m, 0.0, MAX_ROUGHNESS_M, "m")
    _check_range(f"{prefix}.slope_rad", cfg.slope_rad, 0.0, MAX_SLOPE_RAD, "rad")
    _check_range(f"{prefix}.step_height_m", cfg.step_height_m, 0.0, MAX_STEP_HEIGHT_M, "m")
    for name in ("tile_size_m", "cell_size_m", "step_width_m"):
        if not getattr(cfg, name) > 0.0:
            raise ReasanError(f"{prefix}.{name}={getattr(cfg, name)} must be positive; give a length in metres > 0")
    for name in ("num_rows", "num_cols"):
        if getattr(cfg, name) < 1:
            raise ReasanError(f"{prefix}.{name}={getattr(cfg, name)} must be at least 1")
    if not 0.0 <= cfg.platform_size_m <= cfg.tile_size_m:
        raise ReasanError(f"{prefix}.platform_size_m={cfg.platform_size_m} must lie in [0, tile_size_m="
                          f"{cfg.tile_size_m}]")
    cells = cfg.tile_size_m / cfg.cell_size_m
    if abs(cells - round(cells)) > 1e-6:
        raise ReasanError(f"{prefix}.tile_size_m={cfg.tile_size_m} is not a whole number of cell_size_m="
                          f"{cfg.cell_size_m}; choose sizes whose ratio is an integer")
    nodes = (round(cells) * cfg.num_rows + 1) * (round(cells) * cfg.num_cols + 1)
    if nodes > MAX_NODES:
        raise ReasanError(f"the terrain grid would have {nodes} nodes (> {MAX_NODES}); raise {prefix}.cell_size_m or "
                          f"lower {prefix}.num_rows / num_cols / tile_size_m")


def _lerp(bounds: tuple[float, float], t: np.ndarray) -> np.ndarray:
    return bounds[0] + (bounds[1] - bounds[0]) * t


def generate_terrain(cfg: TerrainCfg) -> TerrainField:
    """The height grid of cfg (same seed, same field); checks cfg first."""
    check_terrain_cfg(cfg)
    tile, per_tile = cfg.tile_size_m, round(cfg.tile_size_m / cfg.cell_size_m)
    nrow, ncol = per_tile * cfg.num_rows + 1, per_tile * cfg.num_cols + 1
    difficulty = np.linspace(0.0, 1.0, cfg.num_rows) if cfg.num_rows > 1 else np.zeros(1)
    # each node belongs to one tile; the last node line belongs to the last tile
    tile_row = np.minimum(np.arange(nrow) // per_tile, cfg.num_rows - 1)
    tile_col = np.minimum(np.arange(ncol) // per_tile, cfg.num_cols - 1)
    d = difficulty[tile_row][:, None]  # (nrow, 1)
    heights = np.zeros((nrow, ncol))
    if cfg.kind != "flat":
        rng = np.random.default_rng(cfg.seed)
        heights += rng.uniform(0.0, 1.0, (nrow, ncol)) * _lerp(cfg.roughness_m, d)
    if cfg.kind in ("slopes", "steps"):
        # Chebyshev distance of each node from its tile centre, in metres
        dy = np.abs(np.arange(nrow) * cfg.cell_size_m - (tile_row + 0.5) * tile)[:, None]
        dx = np.abs(np.arange(ncol) * cfg.cell_size_m - (tile_col + 0.5) * tile)[None, :]
        rise_m = tile / 2.0 - np.maximum(np.maximum(dx, dy), cfg.platform_size_m / 2.0)  # 0 at the edge
        rise_m = np.maximum(rise_m, 0.0)
        if cfg.kind == "slopes":
            heights += np.tan(_lerp(cfg.slope_rad, d)) * rise_m
        else:  # a small epsilon so a node exactly on a riser line counts as the upper tread
            heights += np.floor(rise_m / cfg.step_width_m + 1e-9) * _lerp(cfg.step_height_m, d)
    heights = heights.astype(np.float32)

    half_x, half_y = cfg.num_cols * tile / 2.0, cfg.num_rows * tile / 2.0
    cx = -half_x + (np.arange(cfg.num_cols) + 0.5) * tile
    cy = -half_y + (np.arange(cfg.num_rows) + 0.5) * tile
    centers = np.stack(np.meshgrid(cx, cy, indexing="xy"), axis=-1)  # (rows, cols, 2)
    reach = int(np.ceil(FOOTPRINT_RADIUS_M / cfg.cell_size_m))
    spawn = np.zeros((cfg.num_rows, cfg.num_cols))
    for r in range(cfg.num_rows):
        for c in range(cfg.num_cols):
            nr, nc = r * per_tile + per_tile // 2, c * per_tile + per_tile // 2
            spawn[r, c] = heights[max(nr - reach, 0):nr + reach + 1, max(nc - reach, 0):nc + reach + 1].max()
    return TerrainField(cfg, heights, spawn, centers, difficulty)


def add_terrain(spec: mujoco.MjSpec, field: TerrainField) -> None:
    """Add the field's hfield asset and its static geom (collides with the robot, like the floor) to spec.
    The elevation data is written by ``write_heights`` after compiling (the compiler would renormalise it)."""
    nrow, ncol = field.heights_m.shape
    half_x, half_y = field.half_extent_m
    spec.add_hfield(name=GEOM_NAME, size=[half_x, half_y, _elevation_m(field), FIELD_BASE_M], nrow=nrow, ncol=ncol,
                    userdata=np.zeros(nrow * ncol).tolist())
    spec.worldbody.add_geom(name=GEOM_NAME, type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname=GEOM_NAME,
                            contype=0, conaffinity=1, condim=3, group=0, material="grid")


def _elevation_m(field: TerrainField) -> float:
    return max(float(field.heights_m.max()), 1e-3)  # MuJoCo needs a positive elevation scale


def write_heights(model: mujoco.MjModel, field: TerrainField) -> None:
    """Write the field's heights into the compiled model's hfield (data in [0, 1] of the elevation scale)."""
    hfield = model.hfield(GEOM_NAME)
    start, size = int(hfield.adr[0]), int(hfield.nrow[0] * hfield.ncol[0])
    model.hfield_data[start:start + size] = (field.heights_m / _elevation_m(field)).reshape(-1)


def go2_model_with_terrain(cfg: TerrainCfg) -> tuple[mujoco.MjModel, TerrainField]:
    """The Go2 scene on cfg's terrain (the plain go2.xml model for kind flat) and the field it stands on."""
    field = generate_terrain(cfg)
    if cfg.kind == "flat":
        return go2.load_model(), field
    spec = mujoco.MjSpec.from_file(str(go2.MJCF_PATH))
    add_terrain(spec, field)
    # MuJoCo collides a geom with each triangular prism of the field. With its default (native) CCD a 2.2 cm foot
    # pressed deeper than its radius (soft contacts reach ~3 cm at touchdown) gets side-wall normals from the prisms
    # and stays trapped: 17 falls of 10 robots in 10 s on rough ground 0.5 m above the floor plane, 85 % falls in the
    # slopes benchmark. The legacy MPR solver finds the penetration along the line from the prism's centre (below the
    # surface) to the foot, so it pushes feet up: 0-1 falls. Only robot-field pairs use it (the robot meets the plane
    # through primitive colliders and not itself); mujoco_warp keeps its own hfield collider and ignores this flag.
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_NATIVECCD
    model = spec.compile()
    write_heights(model, field)
    return model, field
