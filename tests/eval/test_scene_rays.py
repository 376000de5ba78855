"""The scenarios' sensing with the BVH: in the 40 x 40 maze the BVH path gives the primitive path's fan, LiDAR frame
and clearance within 1e-4 m; in the mesh scene the fan agrees with mj_multiRay in the worlds MuJoCo simulates
(each at its own offset)."""

import math

import mujoco
import numpy as np
import pytest
import torch

pytest.importorskip("warp")
pytest.importorskip("trimesh")

from reasan.eval.scene_batch import scene_batch  # noqa: E402
from reasan.eval.scene_rays import SceneRays, wants_bvh  # noqa: E402
from reasan.eval.systems import ScenarioCfg  # noqa: E402
from reasan.interface import RAY_CLIP_M  # noqa: E402
from reasan.paths import MODELS_DIR  # noqa: E402
from reasan.raycast.fan import fan_angles_rad  # noqa: E402
from reasan.raycast.mid360 import Mid360  # noqa: E402

TOL_M = 1e-4


def poses(n: int, seed: int):
    gen = torch.Generator().manual_seed(seed)
    pos = torch.cat([(torch.rand(n, 2, generator=gen) - 0.5) * 1.2, torch.full((n, 1), 0.32)], dim=1)
    yaw = torch.rand(n, generator=gen) * math.tau
    half = torch.stack([torch.cos(yaw / 2), torch.zeros(n), torch.zeros(n), torch.sin(yaw / 2)], dim=1)
    return pos, yaw, half


def test_maze_bvh_path_equals_the_primitive_path():
    scene = scene_batch(ScenarioCfg(scenario="maze", episodes=4), seed=2)
    bvh, prim = (SceneRays(ScenarioCfg(scenario="maze", static_rays=how), scene) for how in ("bvh", "primitives"))
    assert bvh.bvh is not None and int(bvh.bvh.slot_mask.sum(dim=1).min()) > 700 and prim.bvh is None
    assert not wants_bvh(ScenarioCfg(scenario="maze"), scene)  # auto: the culled primitives are faster on the CPU
    lay = scene.layout
    for seed in range(3):
        pos, yaw, quat = poses(4, seed)
        gaps = lay.footprint_gaps(pos[:, :2])
        a, b = bvh.fan(lay, pos, yaw, gaps), prim.fan(lay, pos, yaw, gaps)
        assert (a - b).abs().max() * RAY_CLIP_M < TOL_M and bool((b < 1.0).any())
        assert torch.equal(bvh.clearance(pos, gaps), prim.clearance(pos, gaps))
        grids = [s.lidar(Mid360(4, torch.Generator().manual_seed(seed)), lay, pos, quat) for s in (bvh, prim)]
        assert (grids[0] - grids[1]).abs().max() < TOL_M and bool((grids[1] < 3.0).any())


@pytest.mark.skipif(not (MODELS_DIR / "loco" / "policy.pt").is_file(), reason="needs the shipped loco model")
def test_mesh_worlds_rays_match_the_simulated_model():
    from reasan.eval.scenarios import ScenarioWorlds
    from reasan.eval.systems import make_systems
    from reasan.raycast.bvh import cast_fan_bvh
    from reasan.raycast.fan import fan_origins_w
    from reasan.scene.obstacles import OBSTACLE_GEOM_GROUP

    worlds = ScenarioWorlds(ScenarioCfg(scenario="mesh", episodes=3), make_systems(["pass-through"])[0], seed=0)
    assert worlds.sensing.bvh is not None and len(set(map(tuple, worlds.scene.offset_xy.tolist()))) == 3
    worlds.sim.forward()  # the scene's mocap pose into the kinematics
    pos, yaw = worlds.inner.base_pos_w.cpu().float(), worlds.inner.base_yaw_rad.cpu().float()
    origins = fan_origins_w(pos, yaw)
    ours = cast_fan_bvh(origins, yaw, worlds.sensing.bvh).distance_m  # along each ray, (N, 3 layers, 180)
    group = np.zeros(6, np.uint8)
    group[OBSTACLE_GEOM_GROUP] = 1  # the scene's geoms only, not the robot's own
    hits = 0
    for w in range(3):
        model, data = worlds.sim.world_model_data(w)
        for layer in range(3):
            heading = float(yaw[w]) + fan_angles_rad().double().numpy()
            vec = np.column_stack([np.cos(heading), np.sin(heading), np.zeros(180)]).reshape(-1)
            dist, geomid = np.zeros(180), np.zeros(180, np.int32)
            mujoco.mj_multiRay(model, data, origins[w, layer].double().numpy(), vec, group, 1, -1, geomid, dist, None,
                               180, mujoco.mjMAXVAL)
            hit = geomid >= 0
            hits += int(hit.sum())
            assert np.abs(ours[w, layer].double().numpy()[hit] - dist[hit]).max() < TOL_M
    assert hits > 1000
    assert bool((worlds.gt_rays < 1.0).any()) and (worlds.clearance > 0.3).all()  # spawns stand clear
