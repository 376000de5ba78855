"""Terrain tiles in one MuJoCo height field: heights by row, determinism, the hfield in the model, the robot on it
in both backends, bad configs."""

from __future__ import annotations

import importlib.util
import math

import mujoco
import numpy as np
import pytest
import torch

from reasan.errors import ReasanError
from reasan.robots.go2 import go2
from reasan.scene.terrain import GEOM_NAME, TerrainCfg, generate_terrain, go2_model_with_terrain
from reasan.tasks.loco_rough import LocoRoughEnv, LocoRoughEnvCfg

FOOT_RADIUS_M = 0.022
SMALL = dict(tile_size_m=4.0, num_rows=3, num_cols=2)
"""A 12 m x 8 m field: 121 x 81 nodes, fast to build and step."""


def row_heights(field, row: int) -> np.ndarray:
    per_tile = round(field.cfg.tile_size_m / field.cfg.cell_size_m)
    return field.heights_m[row * per_tile:(row + 1) * per_tile]


def test_rough_heights_stay_within_each_rows_amplitude():
    field = generate_terrain(TerrainCfg(kind="rough", roughness_m=(0.01, 0.03), **SMALL))
    amplitudes = (0.01, 0.02, 0.03)  # rows spread the range evenly
    for row, amp in enumerate(amplitudes):
        h = row_heights(field, row)
        assert h.min() >= 0.0 and h.max() <= amp + 1e-6
        assert h.max() > 0.95 * amp and abs(float(h.mean()) - amp / 2) < 0.05 * amp  # U(0, amp) fills its range
    assert field.heights_m.dtype == np.float32 and field.heights_m.shape == (3 * 40 + 1, 2 * 40 + 1)


def test_slopes_and_steps_rise_to_the_centre_platform():
    flat_noise = dict(roughness_m=(0.0, 0.0), **SMALL)
    slopes = generate_terrain(TerrainCfg(kind="slopes", slope_rad=(0.1, 0.3), **flat_noise))
    rise_m = SMALL["tile_size_m"] / 2 - 0.5  # edge to platform edge (platform 1 m)
    np.testing.assert_allclose(slopes.spawn_height_m[:, 0], np.tan([0.1, 0.2, 0.3]) * rise_m, rtol=1e-5)
    assert float(np.abs(slopes.heights_m[0, :]).max()) == 0.0  # tile edges meet the floor
    steps = generate_terrain(TerrainCfg(kind="steps", step_height_m=(0.05, 0.05), step_width_m=0.5, **flat_noise))
    risers = steps.heights_m / 0.05
    np.testing.assert_allclose(risers, np.round(risers), atol=1e-4)  # only whole steps
    assert steps.spawn_height_m.max() == pytest.approx(0.05 * math.floor(rise_m / 0.5), abs=1e-6)


def test_same_seed_same_field_other_seed_other_field():
    a = generate_terrain(TerrainCfg(seed=3, **SMALL))
    b = generate_terrain(TerrainCfg(seed=3, **SMALL))
    c = generate_terrain(TerrainCfg(seed=4, **SMALL))
    np.testing.assert_array_equal(a.heights_m, b.heights_m)
    assert not np.array_equal(a.heights_m, c.heights_m)


def test_tile_centres_tile_the_field_around_the_origin():
    field = generate_terrain(TerrainCfg(**SMALL))
    assert field.tile_centers_xy_m.shape == (3, 2, 2)
    np.testing.assert_allclose(field.tile_centers_xy_m[0, 0], [-2.0, -4.0])  # rows along +y, columns along +x
    np.testing.assert_allclose(field.tile_centers_xy_m[2, 1], [2.0, 4.0])


def test_the_hfield_in_the_model_has_the_fields_heights():
    model, field = go2_model_with_terrain(TerrainCfg(**SMALL))
    assert model.nhfield == 1 and model.geom(GEOM_NAME).type[0] == mujoco.mjtGeom.mjGEOM_HFIELD
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    rng = np.random.default_rng(0)
    nrow, ncol = field.heights_m.shape
    half_x, half_y = field.half_extent_m
    floor_only = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)  # group 0: floor plane and terrain, not the robot
    for r, c in zip(rng.integers(0, nrow, 20), rng.integers(0, ncol, 20)):
        start = np.array([-half_x + c * 0.1, -half_y + r * 0.1, 2.0])
        geom = np.array([-1], dtype=np.int32)
        dist = mujoco.mj_ray(model, data, start, np.array([0.0, 0.0, -1.0]), floor_only, 1, -1, geom)
        assert model.geom(int(geom[0])).name == GEOM_NAME
        assert 2.0 - dist == pytest.approx(float(field.heights_m[r, c]), abs=1e-5)


def test_flat_kind_is_the_plain_model():
    model, field = go2_model_with_terrain(TerrainCfg(kind="flat", **SMALL))
    assert model.nhfield == 0 and float(np.abs(field.heights_m).max()) == 0.0


def _standing_env(backend: str, kind: str) -> LocoRoughEnv:
    cfg = LocoRoughEnvCfg(num_envs=3, backend=backend, sim_device="cpu", num_threads=1, terrain_curriculum=False)
    cfg.terrain = TerrainCfg(kind=kind, roughness_m=(0.03, 0.03), slope_rad=(0.3, 0.3), **SMALL)
    cfg.domain_rand.enabled = False
    cfg.noise.enabled = False
    return LocoRoughEnv(cfg)


def _ground_bounds_m(field, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest node of the grid cell under each xy (k, 2): the surface lies between them."""
    half_x, half_y = field.half_extent_m
    c = np.floor((xy[:, 0] + half_x) / field.cfg.cell_size_m).astype(int)
    r = np.floor((xy[:, 1] + half_y) / field.cfg.cell_size_m).astype(int)
    cell = np.stack([field.heights_m[r + i, c + j] for i in (0, 1) for j in (0, 1)], axis=1)
    return cell.min(axis=1), cell.max(axis=1)


def _stand_for_one_second(env: LocoRoughEnv) -> None:
    zero = torch.zeros(env.num_envs, go2.NUM_JOINTS, device=env.device)  # targets = default pose
    for _ in range(50):
        _, _, dones, _ = env.step(zero)
        assert not bool(dones.any()), "a robot fell or sank while standing"


def _backends() -> list[str]:
    """cpu, and warp where mujoco_warp and warp's CPU device are installed (CUDA is not needed)."""
    if importlib.util.find_spec("mujoco_warp") is None:
        return ["cpu"]
    from reasan.devices import warp_has_cpu

    return ["cpu", "warp"] if warp_has_cpu() else ["cpu"]


@pytest.mark.parametrize("backend", _backends())
@pytest.mark.parametrize("kind", ["rough", "slopes"])
def test_the_robot_stands_on_the_terrain(backend, kind):
    env = _standing_env(backend, kind)
    field = env.field
    # levels spread over 3 rows: one robot per row, spawned above its tile's ground (0.46 m up on the slopes)
    assert env.levels.tolist() == [1, 5, 8] and env.terrain_rows(env.levels).tolist() == [0, 1, 2]
    _stand_for_one_second(env)
    foot = env.foot_pos_w.cpu().numpy().reshape(-1, 3)
    low, high = _ground_bounds_m(field, foot[:, :2])
    assert (foot[:, 2] - FOOT_RADIUS_M > low - 0.005).all(), "a foot sank into the terrain"
    assert (foot[:, 2] - FOOT_RADIUS_M < high + 0.005).all(), "a foot is not on the ground"
    assert env.foot_contact.all()
    base = env.base_pos_w.cpu().numpy()
    above_ground = base[:, 2] - _ground_bounds_m(field, base[:, :2])[1]
    assert ((above_ground > 0.25) & (above_ground < 0.40)).all(), f"base not at standing height: {above_ground}"


def test_cpu_and_warp_stand_at_the_same_height():
    if "warp" not in _backends():
        pytest.skip("warp's CPU device is not available")
    heights = []
    for backend in ("cpu", "warp"):
        env = _standing_env(backend, "slopes")
        _stand_for_one_second(env)
        heights.append(env.base_pos_w[:, 2].cpu())
    # contacts differ (MuJoCo: one per touched prism, mujoco_warp: at most four per geom), the resting pose does not
    assert torch.allclose(heights[0], heights[1], atol=5e-3)


@pytest.mark.parametrize("overrides, field_name, fix", [
    (dict(roughness_m=(0.01, 0.5)), "terrain.roughness_m", "use 0 <= low <= high <= 0.1 m"),
    (dict(roughness_m=(0.03, 0.01)), "terrain.roughness_m", "use 0 <= low <= high"),
    (dict(tile_size_m=-8.0), "terrain.tile_size_m", "must be positive"),
    (dict(cell_size_m=0.0), "terrain.cell_size_m", "must be positive"),
    (dict(kind="lava"), "terrain.kind", "use one of flat, rough, slopes, steps"),
    (dict(tile_size_m=8.05), "terrain.tile_size_m", "whole number of cell_size_m"),
    (dict(num_rows=0), "terrain.num_rows", "at least 1"),
])
def test_bad_terrain_cfg_is_one_line_naming_the_field(overrides, field_name, fix):
    with pytest.raises(ReasanError) as err:
        generate_terrain(TerrainCfg(**overrides))
    message = str(err.value)
    assert "\n" not in message and message.startswith(field_name) and fix in message


def test_bad_terrain_fails_before_the_env_builds_anything():
    cfg = LocoRoughEnvCfg(num_envs=10**9, backend="cpu")  # a sim this size could never be built
    cfg.terrain.roughness_m = (0.0, 0.2)
    with pytest.raises(ReasanError, match=r"^env\.terrain\.roughness_m=\(0\.0, 0\.2\) is out of range"):
        LocoRoughEnv(cfg)


def test_the_shipped_loco_walks_the_slopes_without_feet_trapped_in_the_field():
    """Regression: with MuJoCo's native CCD, feet pressed into the prisms got side-wall normals and stayed trapped
    (6 of these 10 robots fell within 4 s); the terrain model's MPR collider keeps them on the surface."""
    from reasan.eval import walk
    from reasan.paths import MODELS_DIR
    from reasan.policies.runners import load_policy

    if not (MODELS_DIR / "loco" / "policy.pt").is_file():
        pytest.skip("no shipped loco model")
    n = 10
    cfg = walk.eval_env_cfg(n, 21.0, randomize=False, seed=0, terrain="slopes")
    cfg.num_threads, cfg.terrain.num_cols = 1, 4
    env = walk.make_env(cfg)
    policy = load_policy(MODELS_DIR / "loco" / "policy.pt", batch=n)
    command = torch.tensor([[1.0, 0.0, 0.0]] * n)
    obs = env.set_commands(command)
    fell = torch.zeros(n, dtype=torch.bool)
    for _ in range(200):
        obs, _, dones, extras = env.step(policy.act(obs["actor"]))
        fell |= dones & ~extras["time_outs"]
        if dones.any():
            policy.reset(dones)
            obs = env.set_commands(command)
    assert int(fell.sum()) <= 1
