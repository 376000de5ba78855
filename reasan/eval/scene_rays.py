"""What the navigation scenarios sense of their scene: the ground-truth fan, the Mid-360 frame and the clearance,
from the obstacle primitives and, for large static geometry, a BVH (reasan.raycast.bvh).

The BVH takes a mesh scene's geometry (which has no primitives) and, with ``static_rays`` bvh, a layout's static
boxes (the maze's walls); cylinders and moving slots stay primitives and the nearer hit wins. Either way the
values are those of the primitive path within 1e-4 m (tests/eval/test_scene_rays.py): the GT fan sees the nearest
``nearest_for_rays`` primitives, the LiDAR the primitives within reasan.raycast.culled.CULL_M, both capped there.
"""

from __future__ import annotations

import math

import torch

from reasan.eval.scene_batch import SceneBatch
from reasan.eval.systems import ScenarioCfg
from reasan.interface import RAY_CLIP_M
from reasan.raycast.culled import CULL_M, obstacles_within
from reasan.raycast.fan_torch import cast_fan_single_origin
from reasan.scene.layouts import ObstacleLayout


def wants_bvh(cfg: ScenarioCfg, scene: SceneBatch) -> bool:
    """Whether this batch casts its static geometry through a BVH (see the module docstring)."""
    return scene.mesh is not None or cfg.static_rays == "bvh"


class SceneRays:
    """Sensing of one batch of worlds; ``bvh`` is None where the primitives do it all."""

    def __init__(self, cfg: ScenarioCfg, scene: SceneBatch):
        self.cfg = cfg
        self.bvh = None
        self._mask = None
        if wants_bvh(cfg, scene):
            from reasan.raycast.bvh import StaticBvh

            if scene.mesh is not None:
                self.bvh = StaticBvh.shared(scene.mesh.soup(), scene.offset_xy)
            else:
                self.bvh = StaticBvh.from_layout(scene.layout)
                self._mask = self.bvh.slot_mask  # these slots are the BVH's: the primitives skip them

    def primitives(self, layout: ObstacleLayout) -> ObstacleLayout:
        """The layout the primitive kernels cast: every slot the BVH does not hold."""
        if self._mask is None:
            return layout
        kind = torch.where(self._mask, torch.full_like(layout.kind, -1), layout.kind)
        return ObstacleLayout(kind, layout.center_xy_m, layout.half_extent_m, layout.yaw_rad, layout.height_m,
                              layout.dynamic)

    def fan(self, layout: ObstacleLayout, pos_w: torch.Tensor, yaw_rad: torch.Tensor,
            gaps_m: torch.Tensor) -> torch.Tensor:
        """The GT rays (N, 180) in [0, 1]: 1 origin x 3 layers, min, clip RAY_CLIP_M, / RAY_CLIP_M; gaps_m (N, K) the
        footprint distances of every slot (ObstacleLayout.footprint_gaps)."""

        prim = self.primitives(layout)
        if self._mask is not None:
            gaps_m = torch.where(self._mask, torch.full_like(gaps_m, math.inf), gaps_m)
        k = min(self.cfg.nearest_for_rays, layout.max_obstacles)
        nl = prim.take(gaps_m.topk(k, dim=1, largest=False).indices)
        hits = cast_fan_single_origin(pos_w, yaw_rad, nl.kind, nl.center_xy_m, nl.half_extent_m, nl.yaw_rad,
                                      nl.height_m, torch.zeros_like(nl.center_xy_m))
        if self.bvh is not None:
            from reasan.raycast.bvh import cast_fan_bvh, nearer
            from reasan.raycast.fan import fan_origins_w

            hits = nearer(hits, cast_fan_bvh(fan_origins_w(pos_w, yaw_rad), yaw_rad, self.bvh, reference_w=pos_w,
                                             max_ray_m=CULL_M))
        return hits.distance_m.amin(dim=1).clamp(max=RAY_CLIP_M) / RAY_CLIP_M

    def clearance(self, pos_w: torch.Tensor, gaps_m: torch.Tensor) -> torch.Tensor:
        """(N,) m from the base origin to the nearest obstacle: footprints, and a mesh scene's surfaces."""
        clear = gaps_m.min(dim=1).values
        if self.bvh is not None and self._mask is None:
            from reasan.raycast.bvh import clearance_bvh

            clear = torch.minimum(clear, clearance_bvh(pos_w, self.bvh, max_m=1.0e3))
        return clear

    def lidar(self, sensor, layout: ObstacleLayout, pos_w: torch.Tensor, quat_w: torch.Tensor) -> torch.Tensor:
        """One Mid-360 frame (N, 30, 180) of reasan.raycast.mid360.Mid360 ``sensor``."""
        return sensor.scan(pos_w, quat_w, obstacles_within(self.primitives(layout), pos_w[:, :2]), static=self.bvh)
