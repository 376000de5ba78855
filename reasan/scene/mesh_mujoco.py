"""A mesh scene in MuJoCo: its convex pieces (reasan.scene.mesh_scene) as mesh geoms on one mocap body, so each
world can carry the shared scene at its own offset (world frame = scene frame - offset: every robot spawns at
its world origin, as the obstacle layouts are robot-centred)."""

from __future__ import annotations

import mujoco
import torch

from reasan.scene.mesh_scene import MeshScene
from reasan.scene.obstacles import OBSTACLE_GEOM_GROUP

SCENE_BODY = "mesh_scene"


def add_mesh_scene(spec: mujoco.MjSpec, scene: MeshScene, name: str = SCENE_BODY) -> None:
    """One mocap body ``name`` with a mesh geom per convex piece; like the obstacle pool, the geoms collide with
    the robot (contype 0, conaffinity 1) and sit in the obstacle geom group, so MuJoCo's own rays see them."""
    body = spec.worldbody.add_body(name=name, mocap=True, pos=[0.0, 0.0, 0.0])
    for i, (vertices, _) in enumerate(scene.pieces):
        mesh = spec.add_mesh(name=f"{name}_{i}")
        mesh.uservert = vertices.reshape(-1).tolist()  # MuJoCo takes the convex hull: the piece itself
        body.add_geom(name=f"{name}_{i}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"{name}_{i}", contype=0,
                      conaffinity=1, group=OBSTACLE_GEOM_GROUP, rgba=[0.55, 0.55, 0.6, 1.0])


def scene_mocap_index(model: mujoco.MjModel, name: str = SCENE_BODY) -> int:
    return int(model.body_mocapid[model.body(name).id])


def place_mesh_scene(sim, offset_xy_m: torch.Tensor, name: str = SCENE_BODY) -> None:
    """Put the scene at -offset_xy_m (N, 2) in each world of a BatchedSim (after every reset: a reset puts mocap
    bodies back at the model's pose)."""
    index = scene_mocap_index(sim.model, name)
    pos = torch.zeros(sim.num_worlds, 3, dtype=sim.mocap_pos.dtype, device=sim.mocap_pos.device)
    pos[:, :2] = -offset_xy_m.to(pos)
    sim.mocap_pos[:, index] = pos
