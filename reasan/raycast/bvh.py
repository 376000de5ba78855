"""Rays against large static geometry through warp's BVH: the 180-ray fan and the Mid-360 LiDAR (CPU and CUDA).

The primitive kernels of reasan.raycast.fan and .lidar test every obstacle for every ray: right for the tens of
obstacles of a training scene, 25-80x slower than this BVH for the ~780 wall boxes of a 40 x 40 maze
(docs/performance.md; reasan.raycast.culled, which keeps the boxes within 3.6 m, is faster still on the CPU), and
of no use for a mesh scene, which has no primitives. Here the static geometry of all worlds is one warp mesh
(``wp.Mesh``) with one BVH *group* per distinct scene: a maze world is its own group (each episode draws its own
maze), worlds that share one scene (a mesh file) share one group and differ by an xy offset (scene frame = world
frame + offset). One mesh keeps one build and one handle for 256-4096 worlds; the group root confines each ray
to its world's subtree.

Only static geometry goes into the BVH: the boxes of a layout's static block (reasan.scene.triangles) and mesh
scenes (reasan.scene.mesh_scene). Cylinders and every moving obstacle stay primitives: cast them with the
primitive kernels and take the nearer hit (``nearer``). Distances follow MuJoCo's mj_ray as the primitive
kernels do (first surface along the ray, the exit from inside a closed surface), the triangle test is warp's
watertight one, so rays do not slip through shared edges. A fan hit reports the obstacle slot of its triangle
(reasan.scene.triangles.MESH_SOURCE for mesh-file geometry) and zero velocity.
"""

from __future__ import annotations

import numpy as np
import torch

from reasan.devices import import_warp, warp_device
from reasan.errors import ReasanError
from reasan.interface import NUM_RAYS
from reasan.raycast.fan import MISS_DISTANCE_M, FanHits, fan_angles_rad
from reasan.raycast.lidar import LIDAR_MISS_M
from reasan.raycast.primitives import ray_box, reported_distance
from reasan.scene.layouts import ObstacleLayout
from reasan.scene.triangles import TriangleSoup, layout_box_soup, static_box_mask

wp = import_warp()

NO_GROUP = -1
"""world_group of a world without static geometry (its rays skip the mesh)."""
_NO_ROOT = -2
"""Root of such a world (-1 would be the global root: every world's triangles)."""
REFINE_M = 1.0e-3
"""A box hit is re-solved on the box itself when that lands within this of the triangle hit (see _refine)."""

if wp is not None:

    @wp.func
    def _refine(t: float, slot: int, w: int, start: wp.vec3, d: wp.vec3, center: wp.array3d(dtype=wp.float32),
                half: wp.array3d(dtype=wp.float32), yaw: wp.array2d(dtype=wp.float32),
                height: wp.array2d(dtype=wp.float32)) -> float:
        # float32 vertices far from the origin are off by up to half an ulp (2e-6 m at 30 m), which a grazing ray
        # magnifies past 1e-4 m; the box's own slab test in its frame (as the primitive kernels) keeps the digits
        if slot < 0:
            return t
        tb = ray_box(start, d, center[w, slot, 0], center[w, slot, 1], half[w, slot, 0], half[w, slot, 1], yaw[w, slot],
                     height[w, slot])
        if tb >= 0.0 and wp.abs(tb - t) < REFINE_M:
            return tb
        return t

    @wp.kernel
    def _root_kernel(mesh: wp.uint64, group: wp.array(dtype=wp.int32), root: wp.array(dtype=wp.int32)):
        # once per build: the lookup costs about a third of a CPU ray
        w = wp.tid()
        root[w] = _NO_ROOT
        if group[w] >= 0:
            root[w] = wp.mesh_get_group_root(mesh, group[w])

    @wp.kernel
    def _fan_kernel(
        mesh: wp.uint64, root: wp.array(dtype=wp.int32), offset: wp.array2d(dtype=wp.float32),
        source: wp.array(dtype=wp.int32), center: wp.array3d(dtype=wp.float32), half: wp.array3d(dtype=wp.float32),
        box_yaw: wp.array2d(dtype=wp.float32), height: wp.array2d(dtype=wp.float32),
        origins: wp.array3d(dtype=wp.float32), reference: wp.array2d(dtype=wp.float32),
        yaw: wp.array(dtype=wp.float32), angles: wp.array(dtype=wp.float32), max_t: float, use_reference: int,
        dist_out: wp.array3d(dtype=wp.float32), id_out: wp.array3d(dtype=wp.int32),
        vel_out: wp.array4d(dtype=wp.float32),
    ):
        w, o, r = wp.tid()
        vel_out[w, o, r, 0] = 0.0  # static geometry does not move
        vel_out[w, o, r, 1] = 0.0
        dist_out[w, o, r] = 1.0e6
        id_out[w, o, r] = -1
        if root[w] == _NO_ROOT:
            return
        ox = origins[w, o, 0]
        oy = origins[w, o, 1]
        oz = origins[w, o, 2]
        heading = yaw[w] + angles[r]
        dx = wp.cos(heading)
        dy = wp.sin(heading)
        start = wp.vec3(ox + offset[w, 0], oy + offset[w, 1], oz)
        along = wp.vec3(dx, dy, 0.0)
        q = wp.mesh_query_ray(mesh, start, along, max_t, root[w])
        if not q.result:
            return
        slot = source[q.face]
        t = _refine(q.t, slot, w, start, along, center, half, box_yaw, height)
        ref = wp.vec3(reference[w, 0], reference[w, 1], reference[w, 2])
        dist_out[w, o, r] = reported_distance(wp.vec3(ox, oy, oz), dx, dy, t, ref, use_reference)  # unshifted
        id_out[w, o, r] = slot

    @wp.kernel
    def _lidar_kernel(
        mesh: wp.uint64, root: wp.array(dtype=wp.int32), offset: wp.array2d(dtype=wp.float32),
        source: wp.array(dtype=wp.int32), center: wp.array3d(dtype=wp.float32), half: wp.array3d(dtype=wp.float32),
        box_yaw: wp.array2d(dtype=wp.float32), height: wp.array2d(dtype=wp.float32),
        origin: wp.array2d(dtype=wp.float32), base_quat: wp.array2d(dtype=wp.float32),
        dirs: wp.array3d(dtype=wp.float32), cap: float, hit_ground: int, dist_out: wp.array2d(dtype=wp.float32),
    ):
        w, r = wp.tid()
        q = wp.quat(base_quat[w, 1], base_quat[w, 2], base_quat[w, 3], base_quat[w, 0])  # warp: xyzw
        o = wp.vec3(origin[w, 0], origin[w, 1], origin[w, 2])
        d = wp.quat_rotate(q, wp.vec3(dirs[w, r, 0], dirs[w, r, 1], dirs[w, r, 2]))
        best = float(cap)
        found = int(0)
        if hit_ground != 0 and d[2] < -1.0e-12:
            tg = -o[2] / d[2]
            if tg >= 0.0 and tg < best:
                best = tg
                found = 1
        if root[w] != _NO_ROOT:  # only surfaces nearer than the ground hit can change the range
            start = wp.vec3(o[0] + offset[w, 0], o[1] + offset[w, 1], o[2])
            hit = wp.mesh_query_ray(mesh, start, d, best, root[w])
            if hit.result:
                t = _refine(hit.t, source[hit.face], w, start, d, center, half, box_yaw, height)
                if t < best:
                    best = t
                    found = 1
        if found == 0:
            best = 1.0e6
        dist_out[w, r] = best

    @wp.kernel
    def _clearance_kernel(mesh: wp.uint64, root: wp.array(dtype=wp.int32), offset: wp.array2d(dtype=wp.float32),
                          points: wp.array2d(dtype=wp.float32), max_dist: float, out: wp.array(dtype=wp.float32)):
        w = wp.tid()
        out[w] = max_dist
        if root[w] == _NO_ROOT:
            return
        p = wp.vec3(points[w, 0] + offset[w, 0], points[w, 1] + offset[w, 1], points[w, 2])
        q = wp.mesh_query_point_no_sign(mesh, p, max_dist)
        if q.result:
            out[w] = wp.length(wp.mesh_eval_position(mesh, q.face, q.u, q.v) - p)


def _require_warp() -> None:
    if wp is None:
        raise ReasanError("BVH ray casting needs warp-lang: pip install warp-lang==1.20.1")


class StaticBvh:
    """The static triangles of N worlds in one warp mesh, one BVH group per distinct scene.

    world_group (N,) int32 (NO_GROUP: no static geometry), offset_xy_m (N, 2) (scene frame = world frame +
    offset), source_id (F,) int32 per triangle, all on ``device``; ``slot_mask`` (N, K) bool: the layout slots the
    mesh holds (from_layout), else None; ``layout``: those slots' boxes, on which box hits are re-solved (scene
    frame; None for mesh-file geometry). Keep the object alive while its mesh id is in use.
    """

    def __init__(self, soup: TriangleSoup, world_group, offset_xy_m=None, device: str | torch.device = "cpu",
                 slot_mask: torch.Tensor | None = None, layout: ObstacleLayout | None = None):
        _require_warp()
        groups = np.asarray(world_group, dtype=np.int32)
        present = np.unique(soup.group)
        missing = sorted(set(groups[groups >= 0].tolist()) - set(present.tolist()))
        if missing:  # an absent group's root is the global root: its worlds would see every other world
            raise ValueError(f"worlds name BVH groups without triangles: {missing[:5]}")
        if soup.num_faces == 0:  # warp cannot build an empty mesh; a far-away sliver that no world uses
            soup = TriangleSoup.of_mesh(np.array([[0, 0, -1e4], [1, 0, -1e4], [0, 1, -1e4]]), [[0, 1, 2]])
        wp.init()
        self.device = torch.device(device)
        wdev = warp_device(self.device)
        self.mesh = wp.Mesh(points=wp.array(soup.vertices_m, dtype=wp.vec3, device=wdev),
                            indices=wp.array(soup.faces.reshape(-1), dtype=wp.int32, device=wdev),
                            groups=wp.array(soup.group, dtype=wp.int32, device=wdev))
        n = len(groups)
        self.world_group = torch.as_tensor(groups, device=self.device)
        self.root = torch.empty(n, dtype=torch.int32, device=self.device)
        wp.launch(_root_kernel, dim=n, device=wdev, inputs=[self.mesh.id, wp.from_torch(self.world_group),
                                                            wp.from_torch(self.root)])
        offset = torch.zeros(n, 2) if offset_xy_m is None else torch.as_tensor(offset_xy_m, dtype=torch.float32)
        if tuple(offset.shape) != (n, 2):
            raise ValueError(f"offset_xy_m: expected ({n}, 2), got {tuple(offset.shape)}")
        self.offset_xy_m = offset.to(self.device).contiguous()
        self.source_id = torch.as_tensor(soup.source_id, device=self.device)
        self.num_groups = int(len(present))
        self.num_faces = soup.num_faces
        self.slot_mask = None if slot_mask is None else slot_mask.to(self.device)
        boxes = layout.to(self.device) if layout is not None else ObstacleLayout.empty(n, 1).to(self.device)
        # a copy: the mesh is built once, so the boxes its hits are re-solved on must not move with the layout
        self._boxes = [_f32(t).clone() for t in (boxes.center_xy_m, boxes.half_extent_m, boxes.yaw_rad, boxes.height_m)]

    @property
    def num_worlds(self) -> int:
        return int(self.world_group.shape[0])

    @staticmethod
    def from_layout(layout: ObstacleLayout, device: str | torch.device = "cpu") -> "StaticBvh":
        """The static boxes of every world of ``layout`` (each world its own group, world frame); ``slot_mask``
        tells which slots it holds (cast the others as primitives)."""
        mask = static_box_mask(layout)
        groups = np.where(mask.any(axis=1), np.arange(layout.num_worlds), NO_GROUP)
        return StaticBvh(layout_box_soup(layout, mask), groups, None, device, torch.as_tensor(mask), layout)

    @staticmethod
    def shared(soup: TriangleSoup, offset_xy_m: torch.Tensor, device: str | torch.device = "cpu") -> "StaticBvh":
        """One scene (all of ``soup`` becomes group 0) seen by N = len(offset_xy_m) worlds, world w at scene xy =
        world xy + offset_xy_m[w]."""
        one = TriangleSoup(soup.vertices_m, soup.faces, np.zeros(soup.num_faces, np.int32), soup.source_id)
        return StaticBvh(one, np.zeros(len(offset_xy_m), np.int32), offset_xy_m, device)

    def inputs(self, dev: torch.device) -> list:
        if warp_device(dev) != warp_device(self.device):
            raise ValueError(f"rays on {dev} but the BVH lives on {self.device}")
        return [self.mesh.id, wp.from_torch(self.root), wp.from_torch(self.offset_xy_m)]

    def box_inputs(self) -> list:
        return [wp.from_torch(self.source_id)] + [wp.from_torch(t) for t in self._boxes]


def _f32(x: torch.Tensor) -> torch.Tensor:
    return x.to(dtype=torch.float32).contiguous()


def cast_fan_bvh(origins_w: torch.Tensor, yaw_rad: torch.Tensor, bvh: StaticBvh,
                 reference_w: torch.Tensor | None = None, num_rays: int = NUM_RAYS,
                 max_ray_m: float = MISS_DISTANCE_M) -> FanHits:
    """The horizontal fan of reasan.raycast.fan.cast_fan against the BVH's triangles: origins_w (N, O, 3), yaw_rad
    (N,), reference_w (N, 3) or None as there. Hits farther than max_ray_m along their ray read as misses
    (MISS_DISTANCE_M, id -1); obstacle_id is the hit triangle's source_id, obstacle_vel_xy zero."""
    _require_warp()
    n, num_origins, _ = origins_w.shape
    dev = origins_w.device
    use_reference = int(reference_w is not None)
    reference = origins_w[:, 0] if reference_w is None else reference_w
    dist = torch.empty(n, num_origins, num_rays, device=dev)
    ids = torch.empty(n, num_origins, num_rays, dtype=torch.int32, device=dev)
    vel = torch.empty(n, num_origins, num_rays, 2, device=dev)
    wp.launch(_fan_kernel, dim=(n, num_origins, num_rays), device=warp_device(dev), inputs=[
        *bvh.inputs(dev), *bvh.box_inputs(), wp.from_torch(_f32(origins_w)), wp.from_torch(_f32(reference)),
        wp.from_torch(_f32(yaw_rad)), wp.from_torch(fan_angles_rad(num_rays).to(dev)), float(max_ray_m), use_reference,
        wp.from_torch(dist), wp.from_torch(ids), wp.from_torch(vel)])
    return FanHits(dist, ids, vel)


def cast_lidar_bvh(origin_w: torch.Tensor, base_quat_w: torch.Tensor, directions: torch.Tensor, bvh: StaticBvh,
                   cap_m: float = LIDAR_MISS_M, hit_ground: bool = True) -> torch.Tensor:
    """Ranges (N, R) from the sensor origins origin_w (N, 3) along directions (N, R, 3) (sensor frame = base
    frame, rotated by base_quat_w (N, 4) wxyz) to the ground plane z = 0 or a BVH triangle; hits farther than
    cap_m read LIDAR_MISS_M (as reasan.raycast.culled.cast_lidar_culled)."""
    _require_warp()
    n, dev = origin_w.shape[0], origin_w.device
    out = torch.empty(n, directions.shape[1], device=dev)
    wp.launch(_lidar_kernel, dim=tuple(out.shape), device=warp_device(dev), inputs=[
        *bvh.inputs(dev), *bvh.box_inputs(), wp.from_torch(_f32(origin_w)), wp.from_torch(_f32(base_quat_w)),
        wp.from_torch(_f32(directions)), float(cap_m), int(hit_ground), wp.from_torch(out)])
    return out


def clearance_bvh(points_w: torch.Tensor, bvh: StaticBvh, max_m: float = 1.0e6) -> torch.Tensor:
    """(N,) distance, m, from each world's point (N, 3) to the nearest triangle (max_m when none is nearer). Point
    queries cannot start at a group root, so this needs a BVH of one group (a shared scene)."""
    _require_warp()
    if bvh.num_groups != 1:
        raise ValueError(f"clearance_bvh needs a BVH of one shared scene, this one has {bvh.num_groups} groups")
    dev = points_w.device
    out = torch.empty(points_w.shape[0], device=dev)
    wp.launch(_clearance_kernel, dim=points_w.shape[0], device=warp_device(dev), inputs=[
        *bvh.inputs(dev), wp.from_torch(_f32(points_w)), float(max_m), wp.from_torch(out)])
    return out


def nearer(a: FanHits, b: FanHits) -> FanHits:
    """Per ray the nearer of two fans' hits (e.g. primitives and the BVH), with that hit's id and velocity."""
    take_b = b.distance_m < a.distance_m
    return FanHits(torch.where(take_b, b.distance_m, a.distance_m), torch.where(take_b, b.obstacle_id, a.obstacle_id),
                   torch.where(take_b[..., None], b.obstacle_vel_xy, a.obstacle_vel_xy))
