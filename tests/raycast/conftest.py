"""Shared by the ray tests: the same obstacles built as MuJoCo geoms, for mj_multiRay to check against."""

import math

import mujoco
import pytest


def build_mujoco_scene(kind, center, half, yaw, height, floor: bool = False) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """Static world geoms: cylinders (kind 0) and yawed boxes (kind 1) standing on z = 0; optional floor plane."""
    spec = mujoco.MjSpec()
    if floor:
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1])
    for i in range(len(kind)):
        geom = spec.worldbody.add_geom()
        if kind[i] == 0:
            geom.type, geom.size = mujoco.mjtGeom.mjGEOM_CYLINDER, [half[i, 0], height[i] / 2, 0]
        else:
            geom.type, geom.size = mujoco.mjtGeom.mjGEOM_BOX, [half[i, 0], half[i, 1], height[i] / 2]
            geom.quat = [math.cos(yaw[i] / 2), 0, 0, math.sin(yaw[i] / 2)]
        geom.pos = [center[i, 0], center[i, 1], height[i] / 2]
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


@pytest.fixture
def mujoco_scene():
    return build_mujoco_scene
