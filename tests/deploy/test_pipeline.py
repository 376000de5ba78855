"""The ONNX pipeline (estimator -> nav -> shield -> loco): parity with the torch policies, model checks,
lineage warnings, input checks; export of ray policies. All models are tiny random-weight ones."""

from __future__ import annotations

import functools
import json
import warnings

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch
import torch.nn as nn

from reasan import config
from reasan.policies.export import export_run
from reasan.artifacts import METADATA_KEY, module_fingerprint, sha256_file
from reasan.deploy.pipeline import Pipeline, PipelineWarning, Sensors
from reasan.policies.runners import TorchOnnxPolicy, TorchPolicy
from reasan.errors import ReasanError
from reasan.policies.frozen import clamp_loco_command
from reasan.robots.go2 import go2
from reasan.sim.actuator import joint_targets, smooth_action
from reasan.interface import LOCO_OBS_LAYOUT
from reasan.tasks.loco_cfg import LocoEnvCfg


class TinyEstimator(nn.Module):
    """Same I/O as the real estimator: grid (1, 15, 30, 180), imu (1, 15, 6) -> rays (1, 180)."""

    def __init__(self):
        super().__init__()
        gen = torch.Generator().manual_seed(5)
        self.elevation = nn.Parameter(torch.randn(30, generator=gen) * 0.1)
        self.time = nn.Parameter(torch.linspace(0.1, 1.0, 15))
        self.imu = nn.Linear(6, 180)

    def forward(self, grid, imu):
        g = (grid * self.elevation[None, None, :, None]).sum(2)  # (1, 15, 180)
        return (g * self.time[None, :, None]).sum(1) + (self.imu(imu) * self.time[None, :, None]).sum(1)


def export_estimator(path, model):
    path.parent.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(model.eval(), (torch.zeros(1, 15, 30, 180), torch.zeros(1, 15, 6)), str(path),
                          input_names=["grid", "imu"], output_names=["rays"], opset_version=17, dynamo=False)
    proto = onnx.load(str(path))
    entry = proto.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, json.dumps({"family": "estimator", "task": "estimator", "iteration": 0})
    onnx.save(proto, str(path))


@pytest.fixture(scope="module")
def stack(tmp_path_factory, tiny_policy):
    """models/{loco,shield,nav,estimator} exported from tiny checkpoints, each trained 'against' the one below."""
    save_checkpoint = functools.partial(tiny_policy, iteration=3, weight_noise=0.3)
    root = tmp_path_factory.mktemp("pipeline")
    models = root / "models"
    ckpts = {"loco": save_checkpoint(root / "runs/loco/model_3.pt", "loco", config.to_dict(LocoEnvCfg()), seed=1)}
    export_run(ckpts["loco"], models / "loco")
    ckpts["shield"] = save_checkpoint(root / "runs/shield/model_3.pt", "shield",
                                      {"loco_model": str(models / "loco")}, seed=2)
    export_run(ckpts["shield"], models / "shield")
    ckpts["nav"] = save_checkpoint(root / "runs/nav/model_3.pt", "nav",
                                   {"shield_model": str(models / "shield"), "loco_model": str(models / "loco")}, seed=3)
    export_run(ckpts["nav"], models / "nav")
    estimator = TinyEstimator()
    export_estimator(models / "estimator" / "estimator.onnx", estimator)
    return {"root": root, "models": models, "ckpts": ckpts, "estimator": estimator}


def random_sensors(rng, **extra) -> Sensors:
    return Sensors(gyro=rng.normal(0, 1, 3), gravity=rng.normal(0, 0.2, 3) + [0, 0, -1],
                   joint_pos=go2.DEFAULT_JOINT_POS_RAD + rng.normal(0, 0.2, 12), joint_vel=rng.normal(0, 3, 12), **extra)


def loco_obs(s: Sensors, command: torch.Tensor, prev: torch.Tensor) -> torch.Tensor:
    """The loco observation as reasan.tasks.loco builds it (raw terms x LOCO_OBS_LAYOUT scales)."""
    scales = torch.tensor([c for _, size, c in LOCO_OBS_LAYOUT for _ in range(size)])
    f = lambda x: torch.as_tensor(np.asarray(x), dtype=torch.float32).reshape(1, -1)  # noqa: E731
    raw = torch.cat([f(s.gyro), f(s.gravity), clamp_loco_command(command),
                     f(s.joint_pos) - f(go2.DEFAULT_JOINT_POS_RAD), f(s.joint_vel), prev], dim=1)
    return raw * scales


def test_shield_loco_pipeline_matches_torch_policies(stack):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a consistent stack: no lineage warning
        pipe = Pipeline.from_models_dir(stack["models"], modules=("shield", "loco"), precision="float")
    assert pipe.modules == ("shield", "loco")
    shield, loco = TorchPolicy(stack["ckpts"]["shield"]), TorchPolicy(stack["ckpts"]["loco"])
    rng = np.random.default_rng(0)
    prev_shield, prev_loco = torch.zeros(1, 3), torch.zeros(1, 12)
    scales = torch.tensor(go2.action_scales(), dtype=torch.float32)
    q0 = torch.tensor(go2.DEFAULT_JOINT_POS_RAD, dtype=torch.float32)
    worst = 0.0
    for _ in range(20):
        s = random_sensors(rng, rays=rng.uniform(0, 1, 180), command=rng.uniform(-3, 3, 3))
        out = pipe.tick(s)
        f = lambda x: torch.as_tensor(np.asarray(x), dtype=torch.float32).reshape(1, -1)  # noqa: E731
        proprio = torch.cat([f(s.gyro) * 0.25, f(s.gravity), f(s.command), prev_shield], dim=1)
        cmd = shield.act(proprio, f(s.rays))
        action = loco.act(loco_obs(s, cmd, prev_loco))
        targets = joint_targets(smooth_action(action, prev_loco, go2.ACTION_SMOOTHING), q0, scales)
        prev_shield, prev_loco = cmd, action
        for mine, ref in ((out.shield_command, cmd), (out.loco_action, action), (out.joint_targets, targets),
                          (out.loco_command, clamp_loco_command(cmd))):
            worst = max(worst, float(np.abs(np.asarray(mine) - ref.numpy().reshape(-1)).max()))
        assert out.nav_command is None and set(out.timings_ms) == {"shield", "loco"}
    assert worst <= 1e-5
    # reset: the same first tick again gives the same output
    rng = np.random.default_rng(0)
    s = random_sensors(rng, rays=rng.uniform(0, 1, 180), command=rng.uniform(-3, 3, 3))
    pipe.reset()
    first = pipe.tick(s)
    pipe.reset()
    np.testing.assert_array_equal(pipe.tick(s).loco_action, first.loco_action)


def test_full_chain_with_estimator_matches_torch(stack):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pipe = Pipeline.from_models_dir(stack["models"], rays="estimator", precision="float")
    assert pipe.modules == ("estimator", "nav", "shield", "loco")
    nav = TorchPolicy(stack["ckpts"]["nav"])
    estimator = stack["estimator"]
    rng = np.random.default_rng(1)
    grids, imus, prev_nav, worst = [], [], torch.zeros(1, 3), 0.0
    for _ in range(20):
        s = random_sensors(rng, lidar_grid=rng.uniform(0, 3, (30, 180)), goal=rng.normal(0, 3, 2))
        out = pipe.tick(s)
        grids.append(torch.as_tensor(s.lidar_grid, dtype=torch.float32) / 3.0)
        imus.append(torch.as_tensor(np.concatenate([s.gravity, s.gyro]), dtype=torch.float32))
        pad = 15 - min(len(grids), 15)  # as the estimator's training data: zero grids, first IMU frame repeated
        grid = torch.stack([torch.zeros(30, 180)] * pad + grids[-15:])[None]
        imu = torch.stack([imus[0]] * pad + imus[-15:])[None]
        with torch.no_grad():
            rays = estimator(grid, imu)
        f = lambda x: torch.as_tensor(np.asarray(x), dtype=torch.float32).reshape(1, -1)  # noqa: E731
        cmd = nav.act(torch.cat([f(s.gyro) * 0.25, f(s.gravity), f(s.goal), prev_nav], dim=1), rays)
        prev_nav = cmd
        worst = max(worst, float(np.abs(out.rays - rays.numpy()[0]).max()), float(np.abs(out.nav_command - cmd.numpy()[0]).max()))
        assert out.shield_command is not None and out.joint_targets.shape == (12,)
    assert worst <= 1e-4  # the estimator sums 15 x 30 x 180 products
    assert set(out.timings_ms) == {"estimator", "nav", "shield", "loco"}


def test_int8_policies_are_the_default_and_follow_the_float_ones(stack, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # each int8 copy stands for the float graph its upper module was trained on
        pipes = [Pipeline.from_models_dir(stack["models"], precision=p) for p in ("int8", "float")]
        assert pipes[0].paths == Pipeline.from_models_dir(stack["models"]).paths
    assert {m: p.name for m, p in pipes[0].paths.items()} == {m: "policy_int8.onnx" for m in ("nav", "shield", "loco")}
    rng = np.random.default_rng(6)
    worst, largest = {}, {}
    for _ in range(30):
        s = random_sensors(rng, rays=rng.uniform(0, 1, 180), goal=rng.normal(0, 3, 2))
        int8, fp32 = (pipe.tick(s) for pipe in pipes)
        for k in ("nav_command", "shield_command", "loco_action"):
            worst[k] = max(worst.get(k, 0.0), float(np.abs(getattr(int8, k) - getattr(fp32, k)).max()))
            largest[k] = max(largest.get(k, 0.0), float(np.abs(getattr(fp32, k)).max()))
    # these tiny random-weight policies on random sensors drift 5-6 % of each output's range through the chain (the
    # shipped ones about 1 %, docs/performance.md); a broken quantisation is off by the whole range
    assert all(0.0 < worst[k] <= 0.1 * largest[k] for k in worst)
    with pytest.raises(ReasanError, match="precision='fp16'; choose 'int8' or 'float'"):
        Pipeline.from_models_dir(stack["models"], precision="fp16")
    old = tmp_path / "models" / "loco"
    old.mkdir(parents=True)
    (old / "policy.onnx").write_bytes((stack["models"] / "loco" / "policy.onnx").read_bytes())
    with pytest.raises(ReasanError, match=r"an export older than the int8 graphs\); add it with `reasan-export "
                                          r"--quantize .*loco`, or load the float graphs"):
        Pipeline.from_models_dir(tmp_path / "models", modules=("loco",))


@pytest.fixture(scope="module")
def fast_estimator(tmp_path_factory):
    """A random-weight fast estimator exported as reasan-train estimator --export does (both graphs)."""
    from reasan.estimator.export import export_estimator
    from reasan.estimator.model import build_estimator
    from reasan.estimator.trainer import CHECKPOINT_FORMAT
    from reasan.train.checkpoint import save_atomic

    torch.manual_seed(3)
    model = build_estimator("fast")
    with torch.no_grad():  # BatchNorm statistics that are not the identity
        model(torch.rand(4, 15, 30, 180), torch.randn(4, 15, 6))
    root = tmp_path_factory.mktemp("fast-estimator")
    save_atomic({"format": CHECKPOINT_FORMAT, "variant": "fast", "epoch": 1, "val_loss": 0.1,
                 "model": model.eval().state_dict()}, root / "run" / "best.pt")
    export_estimator(root / "run", root / "estimator")
    return root / "estimator"


def test_pipeline_runs_the_one_tick_estimator_graph_like_the_full_one(stack, fast_estimator):
    from reasan.deploy.estimator import estimator_onnx

    assert estimator_onnx(fast_estimator).name == "estimator_step.onnx"
    assert estimator_onnx(stack["models"] / "estimator").name == "estimator.onnx"  # older exports: the full graph
    models = stack["models"]
    pipes = [Pipeline(loco=models / "loco/policy.onnx", shield=models / "shield/policy.onnx",
                      estimator=fast_estimator / name) for name in ("estimator_step.onnx", "estimator.onnx")]
    assert [p.estimator.streaming for p in pipes] == [True, False]
    rng = np.random.default_rng(4)
    worst = 0.0
    for tick in range(20):
        if tick == 12:
            for pipe in pipes:
                pipe.reset()
        s = random_sensors(rng, lidar_grid=rng.uniform(0, 3, (30, 180)), command=rng.uniform(-1, 1, 3))
        step, full = (pipe.tick(s) for pipe in pipes)
        worst = max(worst, float(np.abs(step.rays - full.rays).max()))
        np.testing.assert_allclose(step.loco_action, full.loco_action, atol=1e-4)
    assert worst <= 1e-4


def test_estimator_graph_with_wrong_state_is_refused(tmp_path):
    class Step(nn.Module):
        def forward(self, grid, imu, lidar_in, motion_in):
            return grid.sum(1) + imu.sum(), lidar_in, motion_in

    path = tmp_path / "estimator_step.onnx"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(Step(), (torch.zeros(1, 30, 180), torch.zeros(1, 6), torch.zeros(1, 180, 9, 16),
                                   torch.zeros(1, 14, 16)), str(path), input_names=["grid", "imu", "lidar_in", "motion_in"],
                          output_names=["rays", "lidar_out", "motion_out"],
                          opset_version=17, dynamo=False)
    proto = onnx.load(str(path))
    entry = proto.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, json.dumps({"family": "estimator"})
    onnx.save(proto, str(path))
    with pytest.raises(ReasanError, match=r"input 'lidar_in' is \[1, 180, 9, 16\]; expected \[1, 180, 14, 16\]"):
        from reasan.deploy.estimator import OnnxEstimator

        OnnxEstimator(path, 1)


def test_loco_only_pipeline(stack):
    pipe = Pipeline.from_models_dir(stack["models"], modules=("loco",))
    out = pipe.tick(random_sensors(np.random.default_rng(2), command=[9.0, -9.0, 0.5]))
    np.testing.assert_allclose(out.loco_command, [2.5, -1.5, 0.5])
    assert out.shield_command is None and out.rays is None
    with pytest.raises(ReasanError, match="Sensors.command is missing"):
        pipe.tick(random_sensors(np.random.default_rng(2)))


def test_missing_model_is_a_one_line_error(stack, tmp_path):
    with pytest.raises(ReasanError) as err:
        Pipeline.from_models_dir(tmp_path / "models", modules=("shield", "loco"))
    message = str(err.value)
    assert "\n" not in message
    assert "pipeline module 'shield'" in message and "reasan-train shield" in message
    assert "reasan-export" in message and "models/" in message
    with pytest.raises(ReasanError, match="pipeline module 'estimator'.*reasan-train estimator"):
        Pipeline(loco=stack["models"] / "loco/policy.onnx", shield=stack["models"] / "shield/policy.onnx",
                 estimator=tmp_path / "estimator.onnx")


def test_lower_module_mismatch_warns_and_wrong_family_raises(stack, tiny_policy):
    save_checkpoint = functools.partial(tiny_policy, iteration=3, weight_noise=0.3)
    root, models = stack["root"], stack["models"]
    other_loco = save_checkpoint(root / "runs/loco_b/model_7.pt", "loco", config.to_dict(LocoEnvCfg()), seed=11, iteration=7)
    export_run(other_loco, root / "other/loco")
    ckpt = save_checkpoint(root / "runs/shield_b/model_3.pt", "shield", {"loco_model": str(root / "other/loco")}, seed=12)
    export_run(ckpt, root / "other/shield")
    with pytest.warns(PipelineWarning) as record:
        Pipeline(loco=models / "loco/policy.onnx", shield=root / "other/shield/policy.onnx")
    (warning,) = record
    text = str(warning.message)
    assert str(root / "other/shield/policy.onnx") in text and str(root / "other/loco") in text
    assert str(models / "loco/policy.onnx") in text and "iteration 7" in text
    with pytest.raises(ReasanError, match="is a 'shield' model; the pipeline's loco slot needs a 'loco' model"):
        Pipeline(loco=models / "shield/policy.onnx")
    with pytest.raises(ReasanError, match="is a 'nav' model; the pipeline's shield slot"):
        Pipeline(loco=models / "loco/policy.onnx", shield=models / "nav/policy.onnx")
    with pytest.raises(ReasanError, match="needs a shield below it"):
        Pipeline(loco=models / "loco/policy.onnx", nav=models / "nav/policy.onnx")


def test_wrong_ray_size_raises(stack):
    pipe = Pipeline.from_models_dir(stack["models"], modules=("shield", "loco"))
    rng = np.random.default_rng(3)
    with pytest.raises(ReasanError, match=r"Sensors.rays has shape \(90,\); expected \(180,\)"):
        pipe.tick(random_sensors(rng, rays=np.ones(90), command=np.zeros(3)))
    with pytest.raises(ReasanError, match="Sensors.rays contains NaN"):
        pipe.tick(random_sensors(rng, rays=np.full(180, np.nan), command=np.zeros(3)))
    policy = TorchOnnxPolicy(stack["models"] / "shield/policy.onnx")
    with pytest.raises(ReasanError, match=r"input 'ray_obs' expects 180 values .* given shape \(1, 90\)"):
        policy.act(torch.zeros(1, 12), torch.zeros(1, 90))
    with pytest.raises(ReasanError, match=r"takes 2 input\(s\) \(proprio_obs, ray_obs\) but 1 were given"):
        policy.act(torch.zeros(1, 12))
    with pytest.raises(ReasanError, match="non-finite observation in input 'proprio_obs'"):
        policy.act(torch.full((1, 12), float("inf")), torch.zeros(1, 180))
    torch_policy = TorchPolicy(stack["ckpts"]["shield"])
    with pytest.raises(ReasanError, match=r"input 'ray_obs' expects 180 values"):
        torch_policy.act(torch.zeros(1, 12), torch.zeros(1, 179))


def test_export_run_of_a_shield_checkpoint(stack):
    out = stack["models"] / "shield"
    assert {p.name for p in out.iterdir()} == {"policy.onnx", "policy_int8.onnx", "policy.pt", "export.json"}
    session = ort.InferenceSession(str(out / "policy.onnx"), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["proprio_obs", "ray_obs", "h_in", "c_in"]
    assert [o.name for o in session.get_outputs()] == ["actions", "h_out", "c_out"]
    meta = json.loads(session.get_modelmeta().custom_metadata_map[METADATA_KEY])
    assert meta["family"] == "shield" and meta["num_actions"] == 3 and meta["obs_dim"] == 192
    assert [e["name"] for e in meta["proprio_layout"]] == ["base_ang_vel_b", "projected_gravity",
                                                          "input_velocity_command", "last_action"]
    assert sum(e["size"] for e in meta["proprio_layout"]) == meta["input_dims"]["proprio_obs"] == 12
    assert meta["proprio_layout"][0]["scale"] == 0.25
    rays = meta["ray_layout"]
    assert rays["num_rays"] == 180 and rays["first_angle_deg"] == -180.0 and rays["step_deg"] == 2.0
    assert rays["clip_m"] == 3.0 and rays["normalized"]
    assert meta["output"]["names"] == ["v_x", "v_y", "w_z"] and meta["output"]["units"] == ["m/s", "m/s", "rad/s"]
    assert meta["output"]["loco_command_limits"] == [2.5, 1.5, 3.0]
    loco = meta["lower_modules"]["loco"]
    assert loco["sha256"] == sha256_file(stack["models"] / "loco/policy.onnx")
    assert loco["task"] == "loco" and loco["iteration"] == 3 and loco["path"] == str(stack["models"] / "loco")
    nav = json.loads((stack["models"] / "nav/export.json").read_text())
    assert set(nav["lower_modules"]) == {"shield", "loco"} and nav["input_dims"]["proprio_obs"] == 11
    assert json.loads((out / "export.json").read_text())["parity_max_abs_error"] <= 1e-5
    # policy.pt of a ray export loads back as a TorchPolicy
    assert TorchPolicy(out / "policy.pt").input_dims == {"proprio_obs": 12, "ray_obs": 180}


def test_module_fingerprint(stack, tmp_path):
    assert module_fingerprint(tmp_path / "nothing") == {"path": str(tmp_path / "nothing"), "sha256": None}
    ckpt = stack["ckpts"]["loco"]
    by_file = module_fingerprint(ckpt)
    assert by_file["sha256"] == sha256_file(ckpt) and by_file["iteration"] == 3 and by_file["task"] == "loco"
    assert module_fingerprint(ckpt.parent)["sha256"] == by_file["sha256"]  # a run folder: its latest checkpoint
    pt_only = tmp_path / "exported"
    pt_only.mkdir()
    (pt_only / "policy.pt").write_bytes((stack["models"] / "loco/policy.pt").read_bytes())
    assert module_fingerprint(pt_only)["sha256"] == sha256_file(stack["models"] / "loco/policy.pt")


def test_bench_pipeline_smoke(stack, tmp_path, capsys):
    """reasan-bench pipeline with only a loco in models/: shield, nav and estimator are random-weight
    exports of the release's sizes; two ticks per chain."""
    import shutil

    from reasan.cli.bench import main

    shutil.copytree(stack["models"] / "loco", tmp_path / "models" / "loco")
    with warnings.catch_warnings():
        warnings.simplefilter("error", PipelineWarning)  # the random modules record the loco they sit on
        main(["pipeline", "--models-dir", str(tmp_path / "models"), "--ticks", "2", "--warmup", "1",
              "--out", str(tmp_path / "bench.json")])
    text = capsys.readouterr().out
    assert "chain estimator+nav+shield+loco" in text and str(tmp_path / "models" / "loco" / "policy_int8.onnx") in text
    result = json.loads((tmp_path / "bench.json").read_text())
    assert {m: r["model"] for m, r in result["modules"].items()} == {
        "estimator": "random weights (temp)", "nav": "random weights (temp)", "shield": "random weights (temp)",
        "loco": str(tmp_path / "models" / "loco" / "policy_int8.onnx")}
    assert len(result["chains"]) == 5 and "estimator+nav+shield+loco, float policies" in result["chains"]
    assert all(r["median_ms"] > 0 for r in (*result["modules"].values(), *result["float_modules"].values()))


def _without(src, dst, field):
    proto = onnx.load(str(src))
    entry = next(p for p in proto.metadata_props if p.key == METADATA_KEY)
    meta = json.loads(entry.value)
    del meta[field]
    entry.value = json.dumps(meta)
    dst.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(proto, str(dst))
    return dst


def test_a_metadata_field_the_contract_needs_is_named(stack, tmp_path):
    loco = stack["models"] / "loco" / "policy.onnx"
    with pytest.raises(ReasanError, match="its metadata lacks 'action_smoothing', which the pipeline needs"):
        Pipeline(loco=_without(loco, tmp_path / "a" / "policy.onnx", "action_smoothing"))
    with pytest.raises(ReasanError, match="its metadata lacks 'family'"):
        Pipeline(loco=_without(loco, tmp_path / "b" / "policy.onnx", "family"))


def test_a_module_trained_against_a_checkpoint_matches_the_checkpoints_export(stack, tiny_policy, tmp_path):
    import shutil

    models = tmp_path / "models"
    shutil.copytree(stack["models"], models)
    # a nav trained against the shield's run checkpoint, not its export
    nav = tiny_policy(tmp_path / "runs/nav/model_3.pt", "nav", {"shield_model": str(stack["ckpts"]["shield"]),
                                                                "loco_model": str(models / "loco")},
                      seed=3, iteration=3, weight_noise=0.3)
    export_run(nav, models / "nav", force=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the shield's export records the checkpoint: no lineage warning
        Pipeline.from_models_dir(models, modules=("nav", "shield", "loco"), precision="float")
    other = tiny_policy(tmp_path / "runs/other/model_3.pt", "shield", {"loco_model": str(models / "loco")}, seed=9,
                        iteration=3, weight_noise=0.3)
    export_run(other, models / "shield", force=True)
    with pytest.warns(PipelineWarning, match="the pair is untested"):
        Pipeline.from_models_dir(models, modules=("nav", "shield", "loco"), precision="float")
