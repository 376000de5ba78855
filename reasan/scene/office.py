"""The shipped mesh scene: a 24 x 16 m office floor (three rooms north of a 2 m corridor, an open-plan area with
desks and two pillars and a meeting room with an L-shaped counter to the south), built from trimesh solids and
written as reasan/cfg/scenes/office.obj (``python -m reasan.scene.office``).

Walls are separate boxes that overlap where they meet (a wall ends on the other wall's centre line) and share
no vertex, so every wall stays its own closed convex part when the file is read back; the counter is one
concave vertical extrusion, the pillars 24-sided prisms. Wall coordinates are multiples of 1/16 m, exact in
float32, so the ray target and MuJoCo's geoms hold the same numbers.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

OFFICE_OBJ = Path(__file__).resolve().parents[1] / "cfg" / "scenes" / "office.obj"
WALL_HALF_THICKNESS_M = 0.0625
WALL_HEIGHT_M = 2.5

_WALLS_ALONG_X = [  # (y, x from, x to): outer walls run half a thickness past the corners to close them
    (8.0, -12.0625, 12.0625), (-8.0, -12.0625, 12.0625),
    (1.0, -12.0, -9.0), (1.0, -8.0, -1.0), (1.0, 0.0, 7.0), (1.0, 8.0, 12.0),  # corridor, north side: 3 doors
    (-1.0, -12.0, -6.0), (-1.0, -4.0, 6.0), (-1.0, 7.0, 12.0),  # corridor, south side: open plan, meeting room
]
_WALLS_ALONG_Y = [  # (x, y from, y to)
    (-12.0, -8.0, 8.0), (12.0, -8.0, 8.0), (-4.0, 1.0, 8.0), (4.0, 1.0, 8.0), (2.0, -8.0, -1.0),
]
_FURNITURE = [  # (centre x, y, half x, y, height): desks and cabinets
    (-9.0, -3.0, 0.75, 0.375, 0.75), (-9.0, -6.0, 0.75, 0.375, 0.75), (-2.0, -6.5, 0.75, 0.375, 0.75),
    (-10.5, 7.0, 1.0, 0.5, 1.5), (10.5, 7.0, 0.5, 0.5, 1.0),
]
_PILLARS = [(-6.0, -4.5, 0.3), (-1.0, -3.5, 0.3)]  # (x, y, radius)
_COUNTER_XY = [(4.0, -7.5), (8.0, -7.5), (8.0, -6.5), (5.0, -6.5), (5.0, -4.0), (4.0, -4.0)]
_COUNTER_TRIANGLES = [(3, 4, 5), (3, 5, 0), (3, 0, 1), (3, 1, 2)]  # a fan from the reflex corner
COUNTER_HEIGHT_M = 1.0


def box(center_xy, half_xy, height_m: float):
    import trimesh

    out = trimesh.creation.box(extents=[2 * half_xy[0], 2 * half_xy[1], height_m])
    out.apply_translation([center_xy[0], center_xy[1], height_m / 2])
    return out


def extrusion(polygon_xy, triangles, height_m: float):
    """A closed prism over a simple polygon (n, 2) counter-clockwise with its triangulation (indices)."""
    import trimesh

    p = np.asarray(polygon_xy, dtype=np.float64)
    n = len(p)
    verts = np.concatenate([np.column_stack([p, np.zeros(n)]), np.column_stack([p, np.full(n, height_m)])])
    tri = np.asarray(triangles)
    sides = [[i, (i + 1) % n, (i + 1) % n + n] for i in range(n)] + [[i, (i + 1) % n + n, i + n] for i in range(n)]
    return trimesh.Trimesh(verts, np.concatenate([tri[:, ::-1], tri + n, sides]), process=False)


def office_mesh():
    """The office as one trimesh (metres, z up, floor at z = 0)."""
    import trimesh

    t = WALL_HALF_THICKNESS_M
    parts = [box(((a + b) / 2, y), ((b - a) / 2, t), WALL_HEIGHT_M) for y, a, b in _WALLS_ALONG_X]
    parts += [box((x, (a + b) / 2), (t, (b - a) / 2), WALL_HEIGHT_M) for x, a, b in _WALLS_ALONG_Y]
    parts += [box((x, y), (hx, hy), h) for x, y, hx, hy, h in _FURNITURE]
    for x, y, r in _PILLARS:
        pillar = trimesh.creation.cylinder(radius=r, height=WALL_HEIGHT_M, sections=24)
        parts.append(pillar.apply_translation([x, y, WALL_HEIGHT_M / 2]))
    parts.append(extrusion(_COUNTER_XY, _COUNTER_TRIANGLES, COUNTER_HEIGHT_M))
    return trimesh.util.concatenate(parts)


def write_office(path: Path = OFFICE_OBJ) -> Path:
    path.write_text(office_mesh().export(file_type="obj", include_normals=False, include_color=False,
                                         include_texture=False))
    return path


if __name__ == "__main__":
    print(write_office(Path(sys.argv[1]) if len(sys.argv) > 1 else OFFICE_OBJ))
