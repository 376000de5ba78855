"""A model plugged into a slot it does not fit fails before any work with one line naming the file, what it has,
what the slot needs and the fix (reasan.deploy.model_check): another family, joint order, observation layout or ray
count, in ONNX, exported policy.pt and checkpoint form, from the tasks, the shield benchmark, the pipeline and
the CLIs. All models are tiny random-weight ones."""

from __future__ import annotations

import json
import shutil

import onnx
import pytest
import torch

from reasan import config
from reasan.artifacts import METADATA_KEY
from reasan.deploy.pipeline import Pipeline
from reasan.errors import ReasanError
from reasan.deploy.model_check import check_model
from reasan.paths import MODELS_DIR
from reasan.policies.export import export_onnx, export_run
from reasan.policies.runners import build_actor
from reasan.robots.go2 import go2
from reasan.tasks.loco_cfg import LocoEnvCfg


@pytest.fixture(scope="module")
def models(tmp_path_factory, tiny_policy):
    """Exported tiny loco, shield and nav folders (policy.onnx, policy.pt, export.json) and their checkpoints."""
    root = tmp_path_factory.mktemp("model_check")
    env_cfgs = {"loco": config.to_dict(LocoEnvCfg()), "shield": {"loco_model": str(root / "loco")},
                "nav": {"shield_model": str(root / "shield"), "loco_model": str(root / "loco")}}
    for family, env_cfg in env_cfgs.items():
        export_run(tiny_policy(root / "runs" / family / "model_1.pt", family, env_cfg), root / family)
    return root


def edited_export(src, dest, edit):
    """A copy of the exported folder src with edit(metadata) applied to policy.onnx's metadata and export.json."""
    shutil.copytree(src, dest)
    model = onnx.load(str(dest / "policy.onnx"))
    for prop in model.metadata_props:
        if prop.key == METADATA_KEY:
            meta = json.loads(prop.value)
            edit(meta)
            prop.value = json.dumps(meta)
    onnx.save(model, str(dest / "policy.onnx"))
    summary = json.loads((dest / "export.json").read_text())
    edit(summary)
    (dest / "export.json").write_text(json.dumps(summary))
    return dest


def edited_checkpoint(src, dest, edit):
    """A copy of the checkpoint src with edit(infos) applied."""
    ckpt = torch.load(src, weights_only=False)
    edit(ckpt["infos"])
    dest.parent.mkdir(parents=True, exist_ok=True)
    torch.save(ckpt, dest)
    return dest


def wide_ray_shield(models, path, num_rays=360):
    """A shield ONNX whose ray input takes num_rays values (reasan-export refuses to write one)."""
    infos = torch.load(models / "runs/shield/model_1.pt", weights_only=False)["infos"]
    infos["obs_dims"] = {**infos["obs_dims"], "rays": num_rays}
    path.parent.mkdir(parents=True, exist_ok=True)
    export_onnx(build_actor(infos, None), path, {"family": "shield", "task": "shield", "num_actions": 3})
    return path


def one_line_error(fn, *args) -> str:
    with pytest.raises(ReasanError) as err:
        fn(*args)
    message = str(err.value)
    assert "\n" not in message
    return message


def reverse_joints(meta):
    """Reverse the recorded joint order (tiny checkpoints record none: give them this version's first)."""
    meta["joint_names"] = list(reversed(meta.get("joint_names", go2.JOINT_NAMES)))


def test_matching_models_pass_in_every_form(models):
    for family in ("loco", "shield", "nav"):
        for path in (models / family, models / family / "policy.pt", models / "runs" / family):
            assert check_model(path, family, "here").suffix in (".onnx", ".pt")
        assert check_model(MODELS_DIR / family, family, "here") == MODELS_DIR / family / "policy.onnx"


def test_loco_of_another_joint_order(models, tmp_path):
    bad = edited_export(models / "loco", tmp_path / "loco", reverse_joints)
    ckpt = edited_checkpoint(models / "runs/loco/model_1.pt", tmp_path / "run/model_1.pt", reverse_joints)
    for file in (bad / "policy.onnx", bad / "policy.pt", ckpt):
        message = one_line_error(check_model, file, "loco", "the shield task's frozen loco")
        assert message.startswith(f"loco model {str(file)!r} has joint_names entry 0 'RR_calf_joint' (expected "
                                  f"'FL_hip_joint') where the shield task's frozen loco needs the joint order of "
                                  f"reasan.robots.go2.JOINT_NAMES")
        assert "retrain the loco policy" in message


def test_loco_of_another_observation_layout(models, tmp_path):
    def rescale(meta):
        meta["obs_layout"][3]["scale"] = 0.5

    bad = edited_export(models / "loco", tmp_path / "loco", rescale)
    for file in (bad / "policy.onnx", bad / "policy.pt"):
        message = one_line_error(check_model, file, "loco", "the shield task's frozen loco")
        assert ("has obs_layout entry 3 'command_ang_vel_z' size 1 scale 0.5 (expected 'command_ang_vel_z' size 1 "
                "scale 0.25) where the shield task's frozen loco needs reasan.interface.LOCO_OBS_LAYOUT") in message
    ckpt = edited_checkpoint(models / "runs/loco/model_1.pt", tmp_path / "run/model_1.pt",
                             lambda infos: infos["obs_dims"].update(actor=48))
    message = one_line_error(check_model, ckpt, "loco", "the shield task's frozen loco")
    assert "takes inputs obs 48 but the shield task's frozen loco gives obs 45" in message


def test_model_of_another_family(models):
    for file in (models / "nav", models / "nav/policy.pt", models / "runs/nav"):
        message = one_line_error(check_model, file, "loco", "the shield task's frozen loco")
        assert "is a 'nav' model; the shield task's frozen loco needs a 'loco' model" in message
        assert "models/loco" in message and "reasan-train loco" in message


def test_ray_policy_of_another_ray_count(models, tmp_path):
    wide = wide_ray_shield(models, tmp_path / "wide/policy.onnx")
    ckpt = edited_checkpoint(models / "runs/shield/model_1.pt", tmp_path / "run/model_1.pt",
                             lambda infos: infos["obs_dims"].update(rays=90))
    for file, rays in ((wide, 360), (ckpt, 90)):
        message = one_line_error(check_model, file, "shield", "the nav task's frozen shield")
        assert message.startswith(f"shield model {str(file)!r} takes {rays} rays (input ray_obs) but the nav task's "
                                  f"frozen shield gives 180 (reasan.interface.NUM_RAYS)")
    fan = edited_export(models / "nav", tmp_path / "nav", lambda meta: meta["ray_layout"].update(num_rays=90))
    message = one_line_error(check_model, fan / "policy.onnx", "nav", "the scenarios' nav slot")
    assert "has ray_layout num_rays 90 (expected 180) where the scenarios' nav slot needs the fan" in message
    with pytest.raises(ReasanError, match="takes 360 rays .* but the pipeline gives 180"):
        Pipeline(loco=models / "loco/policy.onnx", shield=wide)


def test_tasks_check_their_lower_modules_before_any_work(models, tmp_path, monkeypatch):
    from reasan.tasks import nav, shield

    def no_work(*args, **kwargs):
        raise AssertionError("the scene was built before the lower modules were checked")

    monkeypatch.setattr(shield, "softchase_static", no_work)
    monkeypatch.setattr(nav, "scatter_bank", no_work)
    bad_loco = edited_export(models / "loco", tmp_path / "loco", reverse_joints)
    for fidelity in ("physics", "kinematic"):
        for loco, match in ((bad_loco, "joint_names entry 0"), (models / "nav", "is a 'nav' model")):
            with pytest.raises(ReasanError, match=match):
                shield.ShieldEnv(shield.ShieldEnvCfg(num_envs=2, fidelity=fidelity, loco_model=str(loco)))
    wide = wide_ray_shield(models, tmp_path / "wide/policy.onnx")
    with pytest.raises(ReasanError, match="takes 360 rays .* the nav task's frozen shield gives 180"):
        nav.NavEnv(nav.NavEnvCfg(num_envs=2, shield_model=str(wide)))
    with pytest.raises(ReasanError, match="is a 'nav' model; the nav task's frozen loco needs a 'loco' model"):
        nav.NavEnv(nav.NavEnvCfg(num_envs=2, shield_model=str(models / "shield"), loco_model=str(models / "nav")))


def test_clis_print_one_line(models, tmp_path, cli_error):
    from reasan.cli import play, train

    run_dir = tmp_path / "run"
    line = cli_error(train.main, ["shield", "--fidelity", "physics", "--loco", str(models / "nav"), "--num-envs", "2",
                                  "--run-dir", str(run_dir)])
    assert "is a 'nav' model; the shield task's frozen loco needs a 'loco' model" in line and not run_dir.exists()
    wide = wide_ray_shield(models, tmp_path / "wide/policy.onnx")
    line = cli_error(train.main, ["nav", "--shield", str(wide), "--num-envs", "2", "--run-dir", str(run_dir)])
    assert "takes 360 rays (input ray_obs) but the nav task's frozen shield gives 180" in line
    line = cli_error(play.main, ["shield-bench", "--shield", str(wide), "--loco", str(models / "loco")])
    assert "takes 360 rays (input ray_obs) but the shield benchmark gives 180" in line
    line = cli_error(play.main, ["shield-bench", "--loco", str(models / "shield")])
    assert "is a 'shield' model; the shield benchmark's loco needs a 'loco' model" in line
