"""Obstacles mirrored into MuJoCo: a pool of mocap bodies per world, so that the robot collides with
exactly the primitives the ray fan sees, on both sim backends.

Each pool slot is one mocap body carrying a cylinder geom and a box geom; per world, the slot's kind
selects which of the two is in place (the other is lowered far below the ground), and per-world geom
sizes, bounding boxes and radii give it its dimensions. Unused slots are parked below the ground.
"""

from __future__ import annotations

import mujoco
import torch

from reasan.robots.go2 import go2
from reasan.sim import BatchedSim

OBSTACLE_GEOM_GROUP = 2
"""Geom group of obstacles (the robot is group 1, the floor 0): lets MuJoCo's own rays see only obstacles."""
PARK_Z_M = -20.0
"""Where unused slots wait (below the floor, out of every contact and ray)."""
HIDDEN_GEOM_Z_M = -50.0
"""Offset of the geom a slot does not use this episode."""
KIND_CYLINDER, KIND_BOX = 0, 1
POOL_PREFIX = "obstacle"


def add_obstacle_pool(spec: mujoco.MjSpec, num_slots: int, prefix: str = POOL_PREFIX) -> None:
    """Add ``num_slots`` mocap bodies named ``<prefix>_<i>`` with geoms ``<prefix>_<i>_cyl`` and ``_box``."""
    for i in range(num_slots):
        body = spec.worldbody.add_body(name=f"{prefix}_{i}", mocap=True, pos=[0.0, 0.0, PARK_Z_M])
        for suffix, geom_type, size in (("cyl", mujoco.mjtGeom.mjGEOM_CYLINDER, [0.3, 0.5, 0.0]),
                                        ("box", mujoco.mjtGeom.mjGEOM_BOX, [0.3, 0.3, 0.5])):
            body.add_geom(name=f"{prefix}_{i}_{suffix}", type=geom_type, size=size, contype=0, conaffinity=1,
                          group=OBSTACLE_GEOM_GROUP, rgba=[0.85, 0.45, 0.2, 1.0])


def go2_model_with_obstacles(num_slots: int, mesh_scene=None) -> mujoco.MjModel:
    """The Go2 scene plus a pool of ``num_slots`` obstacle slots, and a reasan.scene.mesh_scene.MeshScene's
    collision pieces where given (reasan.scene.mesh_mujoco)."""
    spec = mujoco.MjSpec.from_file(str(go2.MJCF_PATH))
    add_obstacle_pool(spec, num_slots)
    if mesh_scene is not None:
        from reasan.scene.mesh_mujoco import add_mesh_scene

        add_mesh_scene(spec, mesh_scene)
    model = spec.compile()
    # The compiler marks geoms at their body's origin as "same frame" and then ignores geom_pos;
    # ours are moved per world through geom_pos (to hide the unused kind), so they must not be.
    for g in range(model.ngeom):
        if model.geom(g).name.startswith(POOL_PREFIX + "_"):
            model.geom_sameframe[g] = 0
    return model


def _yaw_quat(yaw_rad: torch.Tensor) -> torch.Tensor:
    half = yaw_rad / 2.0
    zero = torch.zeros_like(half)
    return torch.stack([torch.cos(half), zero, zero, torch.sin(half)], dim=-1)


class ObstaclePool:
    """Writes per-world obstacle sets into a sim's mocap pool. Obstacle tensors follow
    reasan.scene.layouts.ObstacleLayout: kind (k, K) (0 cylinder, 1 box, -1 unused), center_xy_m (k, K, 2),
    half_extent_m (k, K, 2) (cylinder radius in [..., 0]), yaw_rad (k, K), height_m (k, K), bottom at z = 0."""

    def __init__(self, sim: BatchedSim, prefix: str = POOL_PREFIX):
        model, dev = sim.model, sim.device
        self.sim = sim
        bodies = [b for b in range(model.nbody) if model.body(b).name.startswith(prefix + "_")]
        self.num_slots = len(bodies)
        self.mocap_index = torch.tensor([int(model.body_mocapid[b]) for b in bodies], device=dev)
        self.cyl_geom = torch.tensor([model.geom(f"{model.body(b).name}_cyl").id for b in bodies], device=dev)
        self.box_geom = torch.tensor([model.geom(f"{model.body(b).name}_box").id for b in bodies], device=dev)
        self._size = sim.model_field("geom_size")
        self._pos = sim.model_field("geom_pos")
        self._aabb = sim.model_field("geom_aabb")
        self._rbound = sim.model_field("geom_rbound")

    def write(self, world_ids: torch.Tensor, kind: torch.Tensor, center_xy_m: torch.Tensor,
              half_extent_m: torch.Tensor, yaw_rad: torch.Tensor, height_m: torch.Tensor) -> None:
        """Give the worlds ``world_ids`` (k,) these obstacle sets (K <= num_slots; other slots parked)."""
        num = int(kind.shape[1])
        if num > self.num_slots:
            raise ValueError(f"{num} obstacles per world but the model has {self.num_slots} slots")
        dev = self.sim.device
        w = world_ids.to(dev)[:, None]
        kind, half, half_h = kind.to(dev), half_extent_m.to(dev), height_m.to(dev) / 2.0
        slot = torch.arange(num, device=dev)
        zero = torch.zeros_like(half_h)
        # (size, aabb half extents) per geom type, in MuJoCo's conventions
        cyl_size = torch.stack([half[..., 0], half_h, zero], dim=-1)
        cyl_half = torch.stack([half[..., 0], half[..., 0], half_h], dim=-1)
        box_size = torch.stack([half[..., 0], half[..., 1], half_h], dim=-1)
        for geom, size, aabb_half, active in ((self.cyl_geom[slot], cyl_size, cyl_half, kind == KIND_CYLINDER),
                                              (self.box_geom[slot], box_size, box_size, kind == KIND_BOX)):
            self._size[w, geom] = size.to(self._size)
            self._rbound[w, geom] = torch.linalg.vector_norm(aabb_half, dim=-1).to(self._rbound)
            if self._aabb.shape[-1] == 6:  # mujoco: (ngeom, 6) = centre, half sizes
                aabb = torch.cat([torch.zeros_like(aabb_half), aabb_half], dim=-1)
            else:  # mujoco_warp: (ngeom, 2, 3)
                aabb = torch.stack([torch.zeros_like(aabb_half), aabb_half], dim=-2)
            self._aabb[w, geom] = aabb.to(self._aabb)
            offset = torch.zeros(*active.shape, 3, device=dev)
            offset[..., 2] = torch.where(active, 0.0, HIDDEN_GEOM_Z_M)
            self._pos[w, geom] = offset.to(self._pos)
        pos = torch.zeros(w.shape[0], self.num_slots, 3, device=dev)
        pos[..., 2] = PARK_Z_M
        used = kind >= 0
        pos[:, :num, 0:2] = torch.where(used[..., None], center_xy_m.to(dev), 0.0)
        pos[:, :num, 2] = torch.where(used, half_h, PARK_Z_M)
        self.sim.mocap_pos[w, self.mocap_index[None, :]] = pos.to(self.sim.mocap_pos)
        self.sim.mocap_quat[w, self.mocap_index[slot][None, :]] = _yaw_quat(yaw_rad.to(dev)).to(self.sim.mocap_quat)

    def set_poses(self, world_ids: torch.Tensor | None, center_xy_m: torch.Tensor, yaw_rad: torch.Tensor,
                  slots: torch.Tensor | None = None) -> None:
        """Move obstacles (each step, for dynamic ones): centres (k, D, 2) and yaw (k, D) of the slots (D,)
        (default: the first D) of the worlds world_ids (k,) (None: every world)."""
        dev = self.sim.device
        if slots is None:
            slots = torch.arange(center_xy_m.shape[1], device=dev)
        mocap = self.mocap_index[slots.to(dev)]
        if world_ids is None:  # every world: (N, D) through a plain slice and the slot index
            w = slice(None)
        else:
            w, mocap = world_ids.to(dev)[:, None], mocap[None, :]
        pos = self.sim.mocap_pos[w, mocap]
        pos[..., 0:2] = center_xy_m.to(dev).to(pos)
        self.sim.mocap_pos[w, mocap] = pos
        self.sim.mocap_quat[w, mocap] = _yaw_quat(yaw_rad.to(dev)).to(self.sim.mocap_quat)
