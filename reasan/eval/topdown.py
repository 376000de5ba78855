"""Top-down pictures of a scene: obstacles, robot, goal, guidance arrows and the 180 rays (numpy raster)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from reasan.raycast.fan import cast_fan, fan_origins_w, normalized_rays
from reasan.scene.guidance import GuidanceField
from reasan.scene.layouts import ObstacleLayout

COLORS = {"floor": (236, 236, 232), "static": (70, 70, 80), "dynamic": (220, 110, 40), "ray": (150, 195, 240),
          "ray_hit": (200, 40, 40), "robot": (20, 120, 60), "goal": (230, 180, 0), "guide": (165, 165, 165),
          "outline": (255, 255, 255), "goal_outline": (60, 40, 0)}
MARKER_MIN_PX = 7
"""Smallest radius of the robot and goal markers: in a 70 m maze their true size is two or three pixels."""
GUIDE_MIN_PX = 18
"""Guidance arrows are drawn on every k-th cell so that each is at least this long (with a readable head)."""


@dataclass
class View:
    """Square window: centre (m) and side (m) mapped onto size_px pixels (y up)."""

    center_xy_m: tuple[float, float]
    side_m: float
    size_px: int = 800

    def to_px(self, xy: np.ndarray) -> np.ndarray:
        scale = self.size_px / self.side_m
        col = (xy[..., 0] - self.center_xy_m[0] + self.side_m / 2) * scale
        row = (self.center_xy_m[1] + self.side_m / 2 - xy[..., 1]) * scale
        return np.stack([row, col], axis=-1)

    def pixel_centres_m(self) -> np.ndarray:
        idx = (np.arange(self.size_px) + 0.5) * self.side_m / self.size_px
        x = self.center_xy_m[0] - self.side_m / 2 + idx
        y = self.center_xy_m[1] + self.side_m / 2 - idx
        xx, yy = np.meshgrid(x, y)
        return np.stack([xx, yy], axis=-1).reshape(-1, 2)


def _line(img: np.ndarray, view: View, a: np.ndarray, b: np.ndarray, color, width: int = 1) -> None:
    pa, pb = view.to_px(a), view.to_px(b)
    n = int(max(np.abs(pb - pa).max(), 1)) * 2
    pts = pa[None] + (pb - pa)[None] * np.linspace(0, 1, n)[:, None]
    for dr in range(-(width // 2), width // 2 + 1):
        for dc in range(-(width // 2), width // 2 + 1):
            r = np.clip(pts[:, 0].astype(int) + dr, 0, img.shape[0] - 1)
            c = np.clip(pts[:, 1].astype(int) + dc, 0, img.shape[1] - 1)
            img[r, c] = color


def _arrow(img: np.ndarray, view: View, a: np.ndarray, b: np.ndarray, color, width: int = 1) -> None:
    """A line from a to b with a head at b (its barbs a third of the length, 30 degrees off the shaft)."""
    _line(img, view, a, b, color, width)
    back = (a - b) / 3.0
    for turn in (math.pi / 6, -math.pi / 6):
        c, s = math.cos(turn), math.sin(turn)
        _line(img, view, b, b + np.array([c * back[0] - s * back[1], s * back[0] + c * back[1]]), color, width)


def _disc(img: np.ndarray, view: View, center: np.ndarray, radius_m: float, color, min_px: float = 0.0) -> None:
    p = view.to_px(center)
    rad = max(radius_m * view.size_px / view.side_m, min_px)
    rr, cc = np.ogrid[:img.shape[0], :img.shape[1]]
    img[(rr - p[0]) ** 2 + (cc - p[1]) ** 2 <= rad ** 2] = color


def _fill_triangles(img: np.ndarray, view: View, triangles_xy: np.ndarray, color) -> None:
    """Paint the pixels whose centres lie in any of the triangles (T, 3, 2) m."""
    px = view.to_px(triangles_xy)  # (T, 3, [row, col])
    for tri in px[np.abs(np.cross(px[:, 1] - px[:, 0], px[:, 2] - px[:, 0])) > 1e-9]:
        lo = np.clip(np.floor(tri.min(axis=0)).astype(int), 0, view.size_px - 1)
        hi = np.clip(np.ceil(tri.max(axis=0)).astype(int), 0, view.size_px - 1)
        rr, cc = np.meshgrid(np.arange(lo[0], hi[0] + 1) + 0.5, np.arange(lo[1], hi[1] + 1) + 0.5, indexing="ij")
        p = np.stack([rr, cc], axis=-1)
        side = [np.cross(tri[(i + 1) % 3] - tri[i], p - tri[i]) for i in range(3)]
        inside = ((side[0] >= 0) & (side[1] >= 0) & (side[2] >= 0)) | ((side[0] <= 0) & (side[1] <= 0) & (side[2] <= 0))
        img[lo[0]:hi[0] + 1, lo[1]:hi[1] + 1][inside] = color


def render_scene(layout: ObstacleLayout, view: View, robot_xy=(0.0, 0.0), robot_yaw_rad: float = 0.0,
                 goal_xy=None, guidance: GuidanceField | None = None, rays: bool = True, mesh=None) -> np.ndarray:
    """RGB image (size_px, size_px, 3) of world 0 of ``layout`` and a reasan.scene.mesh_scene.MeshScene (its
    pieces' footprints; its rays through reasan.raycast.bvh), in the same frame."""
    world = layout.select([0])
    img = np.empty((view.size_px, view.size_px, 3), np.uint8)
    img[:] = COLORS["floor"]
    if mesh is not None:
        soup = mesh.soup()
        _fill_triangles(img, view, soup.vertices_m[soup.faces][..., :2].astype(np.float64), COLORS["static"])
    pixels = torch.as_tensor(view.pixel_centres_m(), dtype=torch.float32)
    for dynamic, color in ((False, "static"), (True, "dynamic")):
        keep = (world.dynamic[0] == dynamic) & (world.kind[0] >= 0)
        sub = world.select([0])
        sub.kind = torch.where(keep[None], sub.kind, torch.full_like(sub.kind, -1))
        inside = torch.cat([sub.occupied(chunk[None])[0] for chunk in pixels.split(40_000)])
        img.reshape(-1, 3)[inside.numpy()] = COLORS[color]
    if guidance is not None:
        step = guidance.cell_m
        h, w = guidance.shape
        ox, oy = guidance.origin_xy_m
        centres = np.stack(np.meshgrid(ox + (np.arange(w) + 0.5) * step, oy + (np.arange(h) + 0.5) * step), -1)
        centres = centres.reshape(-1, 2)
        every = max(1, math.ceil(GUIDE_MIN_PX / (step * view.size_px / view.side_m)))
        centres = centres.reshape(h, w, 2)[::every, ::every].reshape(-1, 2)
        dirs = guidance.lookup(torch.as_tensor(centres, dtype=torch.float32)).numpy()
        length = 0.6 * every * step
        for c, d in zip(centres, dirs):
            if np.abs(d).sum() > 0:
                _arrow(img, view, c - 0.5 * length * d, c + 0.5 * length * d, COLORS["guide"])
    robot = np.asarray(robot_xy, dtype=np.float32)
    if rays:
        base = torch.tensor([[robot[0], robot[1], 0.3]])
        yaw = torch.tensor([robot_yaw_rad])
        origins = fan_origins_w(base, yaw, layer_heights_m=(0.0,))
        hits = cast_fan(origins, yaw, world.kind, world.center_xy_m, world.half_extent_m, world.yaw_rad, world.height_m,
                        torch.zeros(1, world.max_obstacles, 2), reference_w=base)
        if mesh is not None:
            from reasan.raycast.bvh import StaticBvh, cast_fan_bvh, nearer

            hits = nearer(hits, cast_fan_bvh(origins, yaw, StaticBvh.shared(mesh.soup(), torch.zeros(1, 2)),
                                             reference_w=base))
        dist = normalized_rays(hits.distance_m)[0].numpy() * 3.0
        angles = robot_yaw_rad - math.pi + np.arange(180) * (2 * math.pi / 180)
        for d, a in zip(dist, angles):
            end = robot + d * np.array([math.cos(a), math.sin(a)])
            _line(img, view, robot, end, COLORS["ray"])
            if d < 3.0:
                _disc(img, view, end, 0.03, COLORS["ray_hit"])
    px_m = view.side_m / view.size_px
    if goal_xy is not None:
        goal = np.asarray(goal_xy, dtype=np.float32)
        _disc(img, view, goal, 0.25 + 2 * px_m, COLORS["goal_outline"], MARKER_MIN_PX + 2)
        _disc(img, view, goal, 0.25, COLORS["goal"], MARKER_MIN_PX)
    _disc(img, view, robot, 0.22 + 2 * px_m, COLORS["outline"], MARKER_MIN_PX + 2)
    _disc(img, view, robot, 0.22, COLORS["robot"], MARKER_MIN_PX)
    nose = max(0.45, 2.5 * MARKER_MIN_PX * px_m)
    _arrow(img, view, robot, robot + nose * np.array([math.cos(robot_yaw_rad), math.sin(robot_yaw_rad)]),
           COLORS["robot"], width=3)
    return img
