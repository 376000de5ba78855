"""Obstacles mirrored into MuJoCo: the robot collides with, and MuJoCo's rays see, what the ray fan sees."""

import math

import mujoco
import numpy as np
import pytest
import torch

from reasan.raycast.fan import cast_fan, fan_angles_rad
from reasan.robots.go2 import go2
from reasan.scene.obstacles import OBSTACLE_GEOM_GROUP, ObstaclePool, go2_model_with_obstacles
from reasan.sim import make_sim
from reasan.tasks.loco import go2_pd_joints

# world 0: a box over the robot's trunk and a cylinder ahead; world 1: a rotated box to the left, one slot unused
KIND = torch.tensor([[1, 0, -1], [-1, 1, -1]], dtype=torch.int32)
CENTER = torch.tensor([[[0.0, 0.0], [2.0, 0.3], [0, 0]], [[0, 0], [0.5, 1.5], [0, 0]]])
HALF = torch.tensor([[[0.15, 0.5], [0.3, 0.3], [0, 0]], [[0, 0], [0.6, 0.2], [0, 0]]])
YAW = torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.6, 0.0]])
HEIGHT = torch.tensor([[1.0, 1.2, 0.0], [0.0, 0.8, 0.0]])


def build(backend: str):
    model = go2_model_with_obstacles(4)
    sim = make_sim(model, 2, go2_pd_joints(model), backend=backend, device="cpu")
    q = sim.qpos.clone()
    q[:, 2] = 0.30
    q[:, 3] = 1.0
    q[:, 7:] = torch.as_tensor(go2.DEFAULT_JOINT_POS_RAD)[np.argsort(go2.joint_qpos_indices(model) - 7)].to(q)
    sim.qpos[:] = q
    pool = ObstaclePool(sim)
    pool.write(torch.arange(2), KIND, CENTER, HALF, YAW, HEIGHT)
    sim.forward()
    return sim, pool


@pytest.mark.parametrize("backend", ["cpu", pytest.param("warp", marks=pytest.mark.skipif(
    __import__("importlib").util.find_spec("mujoco_warp") is None, reason="mujoco_warp not installed"))])
def test_robot_collides_only_where_an_obstacle_stands(backend):
    sim, _ = build(backend)
    base = sim.contact_body_names.index("base")
    sim.step(torch.as_tensor(go2.DEFAULT_JOINT_POS_RAD, dtype=torch.float32).expand(2, -1).clone(), 4, 4)
    force = sim.contact_force_max_n[:, base]
    assert float(force[0]) > 1.0, "the box over the trunk must push on the base"
    assert float(force[1]) == 0.0, "world 1 has nothing there"


def test_mujoco_rays_see_what_the_fan_sees():
    sim, _ = build("cpu")
    origin = torch.tensor([[[0.0, 0.0, 0.5]], [[0.0, 0.0, 0.5]]])
    hits = cast_fan(origin, torch.zeros(2), KIND, CENTER, HALF, YAW, HEIGHT, torch.zeros(2, 3, 2))
    angles = fan_angles_rad().double().numpy()
    vec = np.column_stack([np.cos(angles), np.sin(angles), np.zeros(180)]).reshape(-1)
    groups = np.zeros(6, np.uint8)
    groups[OBSTACLE_GEOM_GROUP] = 1
    for world in range(2):
        model, data = sim.world_model_data(world)
        dist, geomid = np.zeros(180), np.zeros(180, np.int32)
        mujoco.mj_multiRay(model, data, np.array([0.0, 0.0, 0.5]), vec, groups, 1, -1, geomid, dist, None, 180,
                           mujoco.mjMAXVAL)
        hit = geomid >= 0
        ours_hit = hits.obstacle_id[world, 0].numpy() >= 0
        assert (hit == ours_hit).all()
        assert hit.sum() > 10
        assert np.abs(hits.distance_m[world, 0].double().numpy()[hit] - dist[hit]).max() < 1e-4


def test_set_poses_moves_obstacles():
    sim, pool = build("cpu")
    moved = CENTER + torch.tensor([1.0, -0.5])
    pool.set_poses(torch.arange(2), moved, YAW + 0.3)
    slot1 = int(pool.mocap_index[1])
    assert torch.allclose(sim.mocap_pos[1, slot1, :2].float(), moved[1, 1])
    assert math.isclose(float(sim.mocap_quat[1, slot1, 3]), math.sin((0.6 + 0.3) / 2), rel_tol=1e-6)
