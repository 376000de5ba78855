"""Scenes from mesh files (.obj, .stl, .glb, .gltf, .ply): load with trimesh, check, bring to metres and z-up with
the floor at z = 0, and split into what the rays see and what MuJoCo collides with. No MDP.

Why the geometry is split this way: MuJoCo collides a mesh geom through its convex hull, so one geom holding a
room would fill the room. The scene is therefore split into its connected parts, and each part becomes
  - itself, when it is a closed convex solid (a wall box, a pillar, a cabinet): one mesh geom, exact;
  - its triangular prisms, when it is a closed vertical extrusion (a floor plan's walls modelled as one solid:
    every face horizontal or vertical, one bottom and one top height): the bottom faces triangulate the
    footprint, and their prisms fill the solid exactly;
  - an error naming the part otherwise (not closed, or concave in 3-D), before any work starts.
The rays (reasan.raycast.bvh) cast against the surfaces of those same pieces, each a closed surface of its
own (as the maze's boxes): they fill exactly the file's solids, so rays from outside meet the file's surface,
and the rays agree with the simulated model to float precision, rays starting inside a solid included
(tests/scene/test_mesh_scene.py). No approximate decomposition (V-HACD and the like, which would also need
packages this project does not ship) moves a wall. Thin parts lying on the floor (a floor slab, a
carpet) are dropped: the simulator's ground plane is the floor.

Units and axes: a file says neither reliably. The scene file names them (``units``, ``up_axis``; glTF is
y-up by its specification, the other formats default to z-up), and a scene whose size does not fit a
0.4 m robot walking one storey (taller than MAX_HEIGHT_M, wider than MAX_SIDE_M, or smaller than
MIN_SIDE_M) is refused with the likely cause (millimetres read as metres, a wrong up axis). Files over
``max_faces`` are decimated by vertex clustering on a ``decimate_cell_m`` grid (flat faces stay flat; a finely
curved part can come out dented, and then is refused as concave like any other).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from reasan.errors import ReasanError
from reasan.scene.triangles import TriangleSoup

SUFFIXES = (".obj", ".stl", ".glb", ".gltf", ".ply")
UNITS_M = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254, "ft": 0.3048}
AXES = {"x": (1, 0, 0), "y": (0, 1, 0), "z": (0, 0, 1), "-x": (-1, 0, 0), "-y": (0, -1, 0), "-z": (0, 0, -1)}
MAX_HEIGHT_M = 20.0
"""One storey for a 0.4 m robot; a 3 m office read in millimetres is 3000 m tall."""
MAX_SIDE_M = 500.0
SIDEWAYS_HEIGHT_M = 5.0
"""Taller than this and than three times its narrow side, a scene lies on its side (a y-up file read as z-up)."""
MIN_SIDE_M = 2.0
"""Less room than this across and the 0.7 m robot cannot walk in it."""
FLOOR_TOL_M = 0.03
"""Parts lying wholly below this height are the floor (the ground plane stands for it)."""
PLANE_TOL_M = 1.0e-4
"""Vertices this far past a face's plane make a part concave; heights this close count as one level."""


@dataclass
class MeshSceneCfg:
    """How to read one mesh file. ``units``: a key of UNITS_M; ``up_axis``: a key of AXES, None = by format
    (y for glTF, z otherwise); ``floor_z_m``: the floor height in the file (after scaling and turning), None =
    the lowest point; ``max_faces``: decimate above this many triangles."""

    path: Path
    units: str = "m"
    up_axis: str | None = None
    floor_z_m: float | None = None
    max_faces: int = 200_000
    decimate_cell_m: float = 0.01


@dataclass
class MeshScene:
    """A checked scene in metres, z up, floor at z = 0. pieces: the convex solids, each (vertices (P, 3), faces
    (Q, 3)): MuJoCo collides with each (its hull is itself) and the rays see their surfaces; bounds_m (2, 3) min /
    max corner; parts: the file's parts kept, dropped_floor: those lying on the floor."""

    path: Path
    pieces: list[tuple[np.ndarray, np.ndarray]]
    bounds_m: np.ndarray
    parts: int
    dropped_floor: int = 0
    decimated_from: int | None = None

    def shifted(self, xy_m) -> "MeshScene":
        """The scene moved by xy_m (2,) m on the ground (into a world's frame: by -offset)."""
        step = np.array([xy_m[0], xy_m[1], 0.0])
        return MeshScene(self.path, [(v + step, f) for v, f in self.pieces], self.bounds_m + step, self.parts,
                         self.dropped_floor, self.decimated_from)

    def soup(self) -> TriangleSoup:
        """Every piece's closed surface in one soup (one group, no obstacle slot)."""
        base = np.cumsum([0] + [len(v) for v, _ in self.pieces[:-1]])
        return TriangleSoup.of_mesh(np.concatenate([v for v, _ in self.pieces]),
                                    np.concatenate([f + b for (_, f), b in zip(self.pieces, base)]))


@dataclass
class Route:
    spawn_xy_m: tuple[float, float]
    goal_xy_m: tuple[float, float]


@dataclass
class MeshSceneFile:
    """A scene file (TOML): the mesh (path relative to the file), how to read it, the routes (spawn, goal) the
    episodes take in turn, and the side of its top-down picture."""

    cfg: MeshSceneCfg
    routes: list[Route] = field(default_factory=list)
    view_side_m: float = 20.0
    name: str = "mesh"


def _fail(path: Path, problem: str) -> ReasanError:
    return ReasanError(f"mesh scene {str(path)!r}: {problem}")


def read_scene_file(path: Path | str) -> MeshSceneFile:
    """Parse a mesh scene TOML (see docs/scenarios.md, "Mesh scenes"); a one-line ReasanError on bad input."""
    path = Path(path)
    if path.suffix.lower() in SUFFIXES:
        raise _fail(path, "is a mesh; pass a scene file (.toml) that names it and its routes (docs/scenarios.md, "
                          "Mesh scenes)")
    if not path.is_file():
        raise _fail(path, "no such scene file")
    try:
        doc = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise _fail(path, f"not a TOML file ({err})") from None
    known = {"mesh", "units", "up_axis", "floor_z_m", "max_faces", "decimate_cell_m", "routes", "view_side_m", "name",
             "generator"}
    unknown = sorted(set(doc) - known)
    if unknown or "mesh" not in doc:
        raise _fail(path, f"unknown key(s) {', '.join(unknown)}" if unknown else "names no mesh (mesh = \"FILE.obj\")")
    cfg = MeshSceneCfg(path.parent / doc["mesh"], doc.get("units", "m"), doc.get("up_axis"), doc.get("floor_z_m"),
                       int(doc.get("max_faces", 200_000)), float(doc.get("decimate_cell_m", 0.01)))
    routes = []
    for i, pair in enumerate(doc.get("routes", [])):
        try:
            spawn, goal = (tuple(float(c) for c in point) for point in pair)
            if len(pair) != 2 or len(spawn) != 2 or len(goal) != 2:
                raise ValueError
        except (TypeError, ValueError):
            raise _fail(path, f"route {i} is not [[spawn x, spawn y], [goal x, goal y]] in metres") from None
        routes.append(Route(spawn, goal))
    return MeshSceneFile(cfg, routes, float(doc.get("view_side_m", 20.0)), str(doc.get("name", path.stem)))


def _read(path: Path):
    import trimesh

    if not path.is_file():
        raise _fail(path, "no such file")
    if path.suffix.lower() not in SUFFIXES:
        raise _fail(path, f"unsupported format {path.suffix!r}; use one of {', '.join(SUFFIXES)}")
    try:
        mesh = trimesh.load(str(path), force="mesh", process=True)
    except Exception as err:  # trimesh raises many kinds on a broken file; each is the user's input
        raise _fail(path, f"cannot be read as a mesh ({type(err).__name__}: {err})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise _fail(path, "cannot be read as a mesh (no triangles in it)")
    return mesh


def up_rotation(up_axis: str) -> np.ndarray:
    """(3, 3) proper rotation taking the file's up axis to +z (x stays x where it can: y-up files keep x)."""
    up = np.asarray(AXES[up_axis], dtype=np.float64)
    x = np.array([1.0, 0, 0]) if abs(up[0]) < 0.5 else np.array([0, 1.0, 0])
    return np.stack([x, np.cross(up, x), up])


def _check_size(path: Path, lo: np.ndarray, hi: np.ndarray, cfg: MeshSceneCfg) -> None:
    ext = hi - lo
    dims = f"{ext[0]:.3g} x {ext[1]:.3g} m, {ext[2]:.3g} m tall"
    hint = f"(units = {cfg.units!r}, up_axis = {cfg.up_axis!r})"
    if ext[2] > MAX_HEIGHT_M or max(ext[:2]) > MAX_SIDE_M:
        raise _fail(path, f"is {dims} {hint}: too large for a 0.4 m robot's storey; likely millimetres or "
                          f"centimetres read as metres: set units (m, cm, mm, in, ft) in the scene file")
    if ext[2] > SIDEWAYS_HEIGHT_M and ext[2] > 3.0 * min(ext[:2]):
        raise _fail(path, f"is {dims} {hint}: a storey on its side; likely a wrong up_axis: set up_axis (x, y, z, "
                          f"-x, -y, -z) in the scene file")
    if max(ext[:2]) < MIN_SIDE_M:
        raise _fail(path, f"is only {dims} {hint}: too small for a 0.4 m robot to walk in; check units")


def _describe(i: int, n: int, v: np.ndarray, f: np.ndarray) -> str:
    lo, hi = v[np.unique(f)].min(axis=0), v[np.unique(f)].max(axis=0)
    return (f"part {i} of {n} ({len(f)} faces, x {lo[0]:.2f}..{hi[0]:.2f}, y {lo[1]:.2f}..{hi[1]:.2f}, "
            f"z {lo[2]:.2f}..{hi[2]:.2f} m)")


def is_convex(vertices: np.ndarray, faces: np.ndarray, tol_m: float = PLANE_TOL_M) -> bool:
    """Whether a closed surface bounds a convex solid: every face's plane has all vertices on one side (needs
    no consistent winding)."""
    tri = vertices[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(normal, axis=1)
    keep = length > 1e-12
    normal, origin = normal[keep] / length[keep, None], tri[keep, 0]
    for chunk in np.array_split(np.arange(len(normal)), max(1, len(normal) * len(vertices) // 2_000_000)):
        offset = np.einsum("fk,fk->f", normal[chunk], origin[chunk])
        side = normal[chunk] @ vertices.T - offset[:, None]  # (faces, vertices) signed distance to each plane
        if ((side.max(axis=1) > tol_m) & (side.min(axis=1) < -tol_m)).any():
            return False
    return True


def _signed_area(tri_xy: np.ndarray) -> np.ndarray:
    """(T,) signed areas of triangles (T, 3, 2), positive counter-clockwise."""
    u, v = tri_xy[:, 1] - tri_xy[:, 0], tri_xy[:, 2] - tri_xy[:, 0]
    return 0.5 * (u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])


_PRISM_FACES = np.array([[0, 2, 1], [3, 4, 5], [0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4], [2, 0, 3], [2, 3, 5]])
"""Outward triangles of a prism over a counter-clockwise bottom triangle 0-1-2 and its top 3-4-5."""


def extrusion_prisms(vertices: np.ndarray, faces: np.ndarray,
                     tol_m: float = PLANE_TOL_M) -> list[tuple[np.ndarray, np.ndarray]] | None:
    """A closed vertical extrusion (every face horizontal or vertical, the horizontal ones at the bottom or the top
    height) as the prisms (vertices (6, 3), faces (8, 3)) over its bottom triangles, which fill it exactly; None
    for any other solid."""
    tri = vertices[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(normal, axis=1)
    tri, nz = tri[length > 1e-12], (normal[:, 2] / np.maximum(length, 1e-300))[length > 1e-12]
    horizontal, vertical = np.abs(nz) > 1.0 - 1e-9, np.abs(nz) < 1e-9
    if not (horizontal | vertical).all():
        return None
    z0, z1 = vertices[:, 2].min(), vertices[:, 2].max()
    flat = tri[horizontal][..., 2]
    bottom = (np.abs(flat - z0) < tol_m).all(axis=1)
    if not (bottom | (np.abs(flat - z1) < tol_m).all(axis=1)).all():
        return None  # a third level (a step, a desk top): not one extrusion
    foot = tri[horizontal][bottom][..., :2]
    top = tri[horizontal][~bottom][..., :2]
    if abs(np.abs(_signed_area(foot)).sum() - np.abs(_signed_area(top)).sum()) > 1e-6 * max(len(foot), 1):
        return None  # the top is not the bottom lifted (a slanted or stepped outline)
    foot = np.where((_signed_area(foot) < 0)[:, None, None], foot[:, [0, 2, 1]], foot)  # counter-clockwise
    return [(np.concatenate([np.column_stack([t, np.full(3, z0)]), np.column_stack([t, np.full(3, z1)])]), _PRISM_FACES)
            for t in foot]


def _decimate(mesh, cfg: MeshSceneCfg):
    """Vertex clustering: snap vertices to a decimate_cell_m grid, merge them, drop the triangles that collapse."""
    import trimesh

    snapped = np.round(mesh.vertices / cfg.decimate_cell_m) * cfg.decimate_cell_m
    out = trimesh.Trimesh(snapped, mesh.faces, process=True)
    out.update_faces(out.nondegenerate_faces())
    out.remove_unreferenced_vertices()
    return out


def load_mesh_scene(cfg: MeshSceneCfg) -> MeshScene:
    """Read, scale, turn z-up, put the floor at z = 0, check size and parts, and split (module docstring); any
    problem is a one-line ReasanError naming the file."""
    path = Path(cfg.path)
    if cfg.units not in UNITS_M:
        raise _fail(path, f"unknown units {cfg.units!r}; valid: {', '.join(UNITS_M)}")
    up = cfg.up_axis if cfg.up_axis is not None else ("y" if path.suffix.lower() in (".glb", ".gltf") else "z")
    if up not in AXES:
        raise _fail(path, f"unknown up_axis {up!r}; valid: {', '.join(AXES)}")
    cfg = MeshSceneCfg(path, cfg.units, up, cfg.floor_z_m, cfg.max_faces, cfg.decimate_cell_m)
    mesh = _read(path)
    mesh.vertices = (np.asarray(mesh.vertices, dtype=np.float64) * UNITS_M[cfg.units]) @ up_rotation(up).T
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    _check_size(path, lo, hi, cfg)
    floor = lo[2] if cfg.floor_z_m is None else float(cfg.floor_z_m)
    mesh.vertices = mesh.vertices - np.array([0.0, 0.0, floor])
    decimated_from = None
    if len(mesh.faces) > cfg.max_faces:
        decimated_from = len(mesh.faces)
        mesh = _decimate(mesh, cfg)
        if len(mesh.faces) > cfg.max_faces:
            raise _fail(path, f"has {decimated_from} triangles, still {len(mesh.faces)} after clustering on "
                              f"{cfg.decimate_cell_m} m; raise decimate_cell_m or max_faces")
    parts = mesh.split(only_watertight=False, repair=False)  # repair would fill holes silently
    pieces, kept, dropped = [], 0, 0
    for i, part in enumerate(parts):
        v, f = np.asarray(part.vertices, dtype=np.float64), np.asarray(part.faces, dtype=np.int64)
        if v[:, 2].max() <= FLOOR_TOL_M:
            dropped += 1
            continue
        if not part.is_watertight:
            raise _fail(path, f"{_describe(i, len(parts), v, f)} is not watertight (open edges): the robot collides "
                              f"with closed solids; close it, or split it into closed parts")
        if is_convex(v, f):
            pieces.append((v, f))
        else:
            prisms = extrusion_prisms(v, f)
            if prisms is None:
                raise _fail(path, f"{_describe(i, len(parts), v, f)} is concave and not a vertical extrusion: MuJoCo "
                                  f"would collide with its convex hull; split it into convex parts (a box per wall)")
            pieces.extend(prisms)
        kept += 1
    if not pieces:
        raise _fail(path, "holds nothing above the floor for the robot to meet")
    every = np.concatenate([v for v, _ in pieces])
    return MeshScene(path, pieces, np.stack([every.min(axis=0), every.max(axis=0)]), kept, dropped, decimated_from)
