"""Scene geometry as triangle soups for a BVH: closed box meshes from the static boxes of an ObstacleLayout, and
soups that tag each triangle with its world (BVH group) and the obstacle slot it came from (pure numpy).

A soup keeps each box a separate closed surface (no boolean union): the first triangle along a ray is then the
first surface of the nearest box, which is exactly what MuJoCo's mj_ray returns for the box geoms (overlapping
maze walls included). Cylinders are not tessellated: MuJoCo simulates them as true cylinders, so the ray casters
keep them as primitives and agree with it to float precision.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reasan.scene.layouts import BOX, ObstacleLayout

MESH_SOURCE = -2
"""source_id of a triangle that belongs to no obstacle slot (a mesh file's geometry); -1 stays "no hit"."""

_UNIT_BOX = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0],
                      [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], dtype=np.float64)
_BOX_FACES = np.array([[0, 3, 2], [0, 2, 1], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                       [2, 3, 7], [2, 7, 6], [0, 4, 7], [0, 7, 3], [1, 2, 6], [1, 6, 5]], dtype=np.int64)
"""12 outward-wound triangles over the 8 corners (bottom 0-3, top 4-7)."""


@dataclass
class TriangleSoup:
    """vertices_m (V, 3) float32; faces (F, 3) int32 into vertices; group (F,) int32: the BVH group (world or
    shared scene) of each triangle; source_id (F,) int32: the obstacle slot a triangle came from, or
    MESH_SOURCE."""

    vertices_m: np.ndarray
    faces: np.ndarray
    group: np.ndarray
    source_id: np.ndarray

    @property
    def num_faces(self) -> int:
        return int(self.faces.shape[0])

    @staticmethod
    def of_mesh(vertices_m: np.ndarray, faces: np.ndarray, group: int = 0) -> "TriangleSoup":
        """One mesh (V, 3), (F, 3) as a soup of a single group, no obstacle slot."""
        f = np.asarray(faces, dtype=np.int32).reshape(-1, 3)
        return TriangleSoup(np.asarray(vertices_m, dtype=np.float32).reshape(-1, 3), f,
                            np.full(len(f), group, np.int32), np.full(len(f), MESH_SOURCE, np.int32))

    @staticmethod
    def concat(soups: list["TriangleSoup"]) -> "TriangleSoup":
        """All triangles of the soups in one (face indices shifted to the joined vertex array)."""
        base = np.cumsum([0] + [len(s.vertices_m) for s in soups[:-1]])
        return TriangleSoup(np.concatenate([s.vertices_m for s in soups]).astype(np.float32),
                            np.concatenate([s.faces + b for s, b in zip(soups, base)]).astype(np.int32),
                            np.concatenate([s.group for s in soups]).astype(np.int32),
                            np.concatenate([s.source_id for s in soups]).astype(np.int32))


def box_triangles(center_xy_m: np.ndarray, half_extent_m: np.ndarray, yaw_rad: np.ndarray,
                  height_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed surfaces of B boxes standing on z = 0: centres (B, 2), half sizes along their own x / y (B, 2), yaw
    about +z (B,), full heights (B,). Returns vertices (B * 8, 3) float64 and faces (B * 12, 3) int64; box b owns
    vertices 8b..8b+7 and faces 12b..12b+11."""
    c, s = np.cos(yaw_rad)[:, None], np.sin(yaw_rad)[:, None]
    lx = _UNIT_BOX[None, :, 0] * half_extent_m[:, None, 0]  # (B, 8)
    ly = _UNIT_BOX[None, :, 1] * half_extent_m[:, None, 1]
    verts = np.stack([center_xy_m[:, None, 0] + c * lx - s * ly, center_xy_m[:, None, 1] + s * lx + c * ly,
                      _UNIT_BOX[None, :, 2] * height_m[:, None]], axis=-1)
    faces = _BOX_FACES[None] + 8 * np.arange(len(center_xy_m))[:, None, None]
    return verts.reshape(-1, 3), faces.reshape(-1, 3)


def static_box_mask(layout: ObstacleLayout) -> np.ndarray:
    """(N, K) bool: the active static boxes of each world, the slots a static BVH takes over."""
    return ((layout.kind == BOX) & ~layout.dynamic).cpu().numpy()


def layout_box_soup(layout: ObstacleLayout, mask: np.ndarray | None = None) -> TriangleSoup:
    """The boxes selected by mask (N, K) (default static_box_mask) as one soup: group = world index, source_id =
    slot index. Coordinates are each world's own frame, as the layout's."""
    mask = static_box_mask(layout) if mask is None else np.asarray(mask, dtype=bool)
    world, slot = np.nonzero(mask)
    verts, faces = box_triangles(layout.center_xy_m.cpu().numpy()[world, slot].astype(np.float64),
                                 layout.half_extent_m.cpu().numpy()[world, slot].astype(np.float64),
                                 layout.yaw_rad.cpu().numpy()[world, slot].astype(np.float64),
                                 layout.height_m.cpu().numpy()[world, slot].astype(np.float64))
    per_face = np.repeat(np.arange(len(world)), 12)
    return TriangleSoup(verts.astype(np.float32), faces.astype(np.int32), world[per_face].astype(np.int32),
                        slot[per_face].astype(np.int32))
