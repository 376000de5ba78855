"""Mesh scenes: the shipped office loads (and is what its generator writes), its rays agree with MuJoCo's model of
its collision pieces, units and axes convert, and every bad input is one line naming the file; a short episode
runs in the office end to end through reasan-play."""

import json
import math

import mujoco
import numpy as np
import pytest
import torch

trimesh = pytest.importorskip("trimesh")
pytest.importorskip("warp")

from reasan.errors import ReasanError  # noqa: E402
from reasan.paths import MODELS_DIR  # noqa: E402
from reasan.raycast.bvh import StaticBvh, cast_fan_bvh, cast_lidar_bvh  # noqa: E402
from reasan.raycast.fan import MISS_DISTANCE_M, fan_angles_rad  # noqa: E402
from reasan.scene.mesh_mujoco import add_mesh_scene  # noqa: E402
from reasan.scene.mesh_scene import (MeshSceneCfg, extrusion_prisms, is_convex, load_mesh_scene,  # noqa: E402
                                     read_scene_file)
from reasan.scene.office import OFFICE_OBJ, box, extrusion, office_mesh, write_office  # noqa: E402

TOL_M = 1e-4
OFFICE_TOML = OFFICE_OBJ.with_suffix(".toml")
L_FAN = [(3, 4, 5), (3, 5, 0), (3, 0, 1), (3, 1, 2)]
"""Triangles of an L-shaped hexagon, a fan from its reflex corner 3."""


def stair():
    """A closed L-profile solid stood up: a step, three heights (concave, no vertical extrusion)."""
    solid = extrusion([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)], L_FAN, 1.0)
    solid.vertices[:, [1, 2]] = solid.vertices[:, [2, 1]]
    return solid


@pytest.fixture(scope="module")
def office():
    return load_mesh_scene(MeshSceneCfg(OFFICE_OBJ))


def mujoco_of(scene, floor: bool = False):
    spec = mujoco.MjSpec()
    if floor:
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1])
    add_mesh_scene(spec, scene)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def mj_rays(model, data, origin, vec):
    count = len(vec)
    dist, geomid = np.zeros(count), np.zeros(count, np.int32)
    mujoco.mj_multiRay(model, data, np.asarray(origin, np.float64), vec.reshape(-1), None, 1, -1, geomid, dist, None,
                       count, mujoco.mjMAXVAL)
    return dist, geomid


def test_shipped_office_loads_and_is_its_generators_output(office, tmp_path):
    assert office.parts == 22 and len(office.pieces) == 25  # 21 convex parts + the counter's 4 prisms
    assert np.allclose(office.bounds_m, [[-12.0625, -8.0625, 0.0], [12.0625, 8.0625, 2.5]])
    assert OFFICE_OBJ.stat().st_size < 100_000
    again = load_mesh_scene(MeshSceneCfg(write_office(tmp_path / "office.obj")))
    assert all(np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) for a, b in zip(office.pieces, again.pieces))
    file = read_scene_file(OFFICE_TOML)
    assert file.name == "office" and len(file.routes) >= 4 and file.cfg.path == OFFICE_OBJ


def test_convex_and_extrusion_checks():
    b = box((0.0, 0.0), (1.0, 0.5), 2.0)
    assert is_convex(np.asarray(b.vertices), np.asarray(b.faces))
    counter = extrusion([(0, 0), (4, 0), (4, 1), (1, 1), (1, 3), (0, 3)], L_FAN, 1.0)
    v, f = np.asarray(counter.vertices), np.asarray(counter.faces)
    assert counter.is_watertight and not is_convex(v, f)
    prisms = extrusion_prisms(v, f)
    volume = sum(trimesh.Trimesh(pv, pf).volume for pv, pf in prisms)
    assert len(prisms) == 4 and volume == pytest.approx(counter.volume) == pytest.approx(6.0)
    step = stair()
    sv, sf = np.asarray(step.vertices), np.asarray(step.faces)
    assert step.is_watertight and not is_convex(sv, sf) and extrusion_prisms(sv, sf) is None


def test_office_fan_and_lidar_match_mj_multiray(office):
    model, data = mujoco_of(office)
    bvh = StaticBvh.shared(office.soup(), torch.zeros(1, 2))
    rng = np.random.default_rng(0)
    num_origins = 150
    origins = np.column_stack([rng.uniform(-12.5, 12.5, (num_origins, 2)), rng.uniform(0.02, 2.45, num_origins)])
    origins[:3] = [[4.5, -5.0, 0.5], [6.0, -7.0, 0.5], [-6.0, -4.5, 1.0]]  # inside the counter (2 prisms), a pillar
    yaw = 0.41
    hits = cast_fan_bvh(torch.as_tensor(origins, dtype=torch.float32)[None], torch.tensor([yaw]), bvh)
    headings = yaw + fan_angles_rad().double().numpy()
    vec = np.column_stack([np.cos(headings), np.sin(headings), np.zeros(180)])
    n_hit = n_miss = 0
    for o in range(num_origins):
        dist, geomid = mj_rays(model, data, origins[o], vec)
        ours, hit = hits.distance_m[0, o].double().numpy(), geomid >= 0
        n_hit, n_miss = n_hit + int(hit.sum()), n_miss + int((~hit).sum())
        assert np.abs(ours[hit] - dist[hit]).max(initial=0.0) < TOL_M, o
        assert (ours[~hit] == MISS_DISTANCE_M).all()
    assert n_hit > 15_000 and n_miss > 100  # origins outside the walls see past them
    model, data = mujoco_of(office, floor=True)
    dirs = rng.normal(size=(6000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    for origin in ([1.0, 0.2, 0.45], [4.5, -5.0, 0.5]):  # the corridor; inside the counter
        out = cast_lidar_bvh(torch.tensor([origin]), torch.tensor([[1.0, 0, 0, 0]]),
                             torch.as_tensor(dirs, dtype=torch.float32)[None], bvh)[0].double().numpy()
        dist, geomid = mj_rays(model, data, origin, dirs)
        near = (geomid >= 0) & (dist < 10.0)
        assert near.sum() > 3000 and np.abs(out[near] - dist[near]).max() < TOL_M


def test_units_and_up_axis_convert(office, tmp_path):
    """The office in centimetres and y-up as a glTF binary reads back as the shipped one."""
    mesh = office_mesh()
    mesh.apply_scale(100.0)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(-math.pi / 2, [1, 0, 0]))  # z-up -> y-up
    path = tmp_path / "office_cm.glb"
    mesh.export(path)
    scene = load_mesh_scene(MeshSceneCfg(path, units="cm"))  # glTF: y-up by default
    assert np.allclose(scene.bounds_m, office.bounds_m, atol=1e-5) and len(scene.pieces) == len(office.pieces)
    with pytest.raises(ReasanError, match="wrong up_axis"):
        load_mesh_scene(MeshSceneCfg(path, units="cm", up_axis="z"))


def error_of(cfg) -> str:
    with pytest.raises(ReasanError) as err:
        load_mesh_scene(cfg)
    text = str(err.value)
    assert "\n" not in text and str(cfg.path) in text
    return text


def test_bad_mesh_files_are_one_line_errors(tmp_path):
    assert "no such file" in error_of(MeshSceneCfg(tmp_path / "missing.obj"))
    (tmp_path / "garbage.obj").write_text("not\nan obj\nv 1 2\nf 1 2 3 4\n")
    assert "cannot be read as a mesh" in error_of(MeshSceneCfg(tmp_path / "garbage.obj"))
    (tmp_path / "garbage.glb").write_bytes(b"\x00garbage" * 8)
    assert "cannot be read as a mesh" in error_of(MeshSceneCfg(tmp_path / "garbage.glb"))
    (tmp_path / "scene.fbx").write_text("x")
    assert "unsupported format" in error_of(MeshSceneCfg(tmp_path / "scene.fbx"))
    open_box = box((0.0, 0.0), (1.0, 1.0), 1.0)
    open_box.update_faces(np.arange(len(open_box.faces)) != 3)  # a hole in one side
    trimesh.util.concatenate([open_box, box((4.0, 0.0), (0.5, 0.5), 1.0)]).export(tmp_path / "open.stl")
    assert "not watertight" in error_of(MeshSceneCfg(tmp_path / "open.stl"))
    millimetres = office_mesh().apply_scale(1000.0)
    millimetres.export(tmp_path / "office_mm.stl")
    assert "millimetres" in error_of(MeshSceneCfg(tmp_path / "office_mm.stl"))
    assert "too small" in error_of(MeshSceneCfg(OFFICE_OBJ, units="mm"))
    trimesh.util.concatenate([stair(), box((5.0, 0.0), (0.5, 0.5), 1.0)]).export(tmp_path / "stair.obj")
    assert "concave" in error_of(MeshSceneCfg(tmp_path / "stair.obj"))
    assert "unknown units" in error_of(MeshSceneCfg(OFFICE_OBJ, units="furlong"))
    assert "still 440 after clustering" in error_of(MeshSceneCfg(OFFICE_OBJ, max_faces=100))


def test_floor_slab_is_dropped_and_large_files_are_decimated(tmp_path):
    slab = box((0.0, 0.0), (6.0, 6.0), 0.02)
    walls = [box((0.0, y), (5.0, 0.1), 1.0).apply_translation([0, 0, 0.02]) for y in (-3.0, 3.0)]
    trimesh.util.concatenate([slab, *walls]).export(tmp_path / "room.obj")
    scene = load_mesh_scene(MeshSceneCfg(tmp_path / "room.obj"))
    assert scene.dropped_floor == 1 and scene.parts == 2 and scene.bounds_m[0, 2] == pytest.approx(0.02)
    fine = box((0.0, 0.0), (1.0, 1.0), 2.0).subdivide().subdivide().subdivide().subdivide()  # 3072 coplanar slivers
    fine.export(tmp_path / "fine.stl")
    scene = load_mesh_scene(MeshSceneCfg(tmp_path / "fine.stl", max_faces=1000, decimate_cell_m=0.25))
    faces = sum(len(f) for _, f in scene.pieces)
    assert scene.decimated_from == 3072 and faces <= 1000 and np.allclose(scene.bounds_m, [[-1, -1, 0], [1, 1, 2]])


def test_bad_scene_files(tmp_path):
    from reasan.eval.scene_batch import mesh_routes
    from reasan.eval.systems import ScenarioCfg

    with pytest.raises(ReasanError, match="is a mesh; pass a scene file"):
        read_scene_file(OFFICE_OBJ)
    (tmp_path / "s.toml").write_text(f'mesh = "{OFFICE_OBJ}"\ncolour = "red"\n')
    with pytest.raises(ReasanError, match="unknown key"):
        read_scene_file(tmp_path / "s.toml")
    (tmp_path / "s.toml").write_text(f'mesh = "{OFFICE_OBJ}"\nroutes = [[[0.0, 0.0], [1.0]]]\n')
    with pytest.raises(ReasanError, match="route 0 is not"):
        read_scene_file(tmp_path / "s.toml")
    (tmp_path / "s.toml").write_text(f'mesh = "{OFFICE_OBJ}"\n')
    with pytest.raises(ReasanError, match="names no routes"):
        mesh_routes(ScenarioCfg(scenario="mesh", mesh_scene=str(tmp_path / "s.toml")), 1)
    (tmp_path / "s.toml").write_text(f'mesh = "{OFFICE_OBJ}"\nroutes = [[[0.0, 0.0], [-4.0, 5.0]]]\n')
    with pytest.raises(ReasanError, match="route 0's goal .* from the geometry"):  # inside a wall
        mesh_routes(ScenarioCfg(scenario="mesh", mesh_scene=str(tmp_path / "s.toml")), 1)


@pytest.mark.skipif(not all((MODELS_DIR / m / "policy.pt").is_file() for m in ("loco", "shield", "nav")),
                    reason="needs the shipped models")
def test_reasan_play_runs_an_episode_in_the_office(tmp_path, capsys):
    from reasan.cli import play

    out = tmp_path / "office.json"
    play.main(["mesh", "--episodes", "2", "--episode-s", "2", "--out", str(out)])
    text = capsys.readouterr().out
    assert text.count("mesh:") == 1 and "REASAN" in text
    result = json.loads(out.read_text())
    stats = result["systems"]["REASAN"]
    parts = sum(stats[k]["mean"] for k in ("success_percent", "termination_percent", "timeout_percent"))
    assert parts == pytest.approx(100.0) and 0.0 < stats["min_clearance_m"]["mean"] < 10.0
    assert result["config"]["static_rays"] == "auto" and result["config"]["mesh_scene"] is None
