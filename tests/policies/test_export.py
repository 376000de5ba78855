"""ONNX export of the recurrent actor: metadata, torch/ONNX Runtime parity, the two policy runners."""

from __future__ import annotations

import json

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from reasan.policies.export import PARITY_TOLERANCE, export_run, rollout_parity
from reasan.artifacts import METADATA_KEY
from reasan.deploy.policy import OnnxPolicy
from reasan.policies.runners import TorchOnnxPolicy, TorchPolicy, build_actor, load_policy
from reasan.errors import ReasanError
from reasan.robots.go2 import go2
from reasan.interface import LOCO_OBS_LAYOUT
from reasan.tasks.loco import LocoEnv
from reasan.train.checkpoint import load_checkpoint


def onnx_metadata(path) -> dict:
    model = onnx.load(str(path))
    props = {p.key: p.value for p in model.metadata_props}
    return json.loads(props[METADATA_KEY])


def test_export_outputs_and_parity(exported, checkpoint_path):
    assert {p.name for p in exported.iterdir()} == {"policy.onnx", "policy_int8.onnx", "policy.pt", "export.json"}
    summary = json.loads((exported / "export.json").read_text())
    assert 0.0 <= summary["parity_max_abs_error"] <= 1e-5
    assert summary["checkpoint"] == str(checkpoint_path)
    assert summary["iteration"] == 2
    assert summary["obs_dim"] == 45 and summary["num_actions"] == 12


def test_onnx_metadata(exported):
    meta = onnx_metadata(exported / "policy.onnx")
    assert meta["joint_names"] == list(go2.JOINT_NAMES)
    np.testing.assert_allclose(meta["default_joint_pos_rad"], go2.DEFAULT_JOINT_POS_RAD)
    assert meta["kp"] == 35.0 and meta["kd"] == 0.5
    assert meta["action_scale"] == 0.25 and meta["hip_scale_factor"] == 0.5 and meta["action_smoothing"] == 0.8
    assert meta["policy_dt_s"] == pytest.approx(0.02)
    assert meta["obs_layout"] == [{"name": n, "size": s, "scale": c} for n, s, c in LOCO_OBS_LAYOUT]
    assert sum(e["size"] for e in meta["obs_layout"]) == meta["obs_dim"] == 45
    assert meta["command_scale"] == [2.0, 2.0, 0.25]
    assert meta["unitree_motor_index"] == list(go2.UNITREE_MOTOR_INDEX)
    assert meta["family"] == "loco" and meta["task"] == "loco" and meta["rnn_hidden_dim"] == 256


def test_onnx_io_and_dynamic_batch(exported):
    session = ort.InferenceSession(str(exported / "policy.onnx"), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["obs", "h_in", "c_in"]
    assert [o.name for o in session.get_outputs()] == ["actions", "h_out", "c_out"]
    for batch in (1, 3):
        h = np.zeros((1, batch, 256), np.float32)
        a, h2, c2 = session.run(None, {"obs": np.ones((batch, 45), np.float32), "h_in": h, "c_in": h})
        assert a.shape == (batch, 12) and h2.shape == (1, batch, 256) and c2.shape == (1, batch, 256)
        assert np.isfinite(a).all()


def test_rollout_parity_direct(exported, checkpoint_path):
    ckpt = load_checkpoint(checkpoint_path)
    actor = build_actor(ckpt["infos"], ckpt["actor_state_dict"])
    err = rollout_parity(actor, exported / "policy.onnx", steps=50)
    assert err <= PARITY_TOLERANCE == 5e-5


def test_onnx_and_torch_policies_agree_on_env_rollout(exported, trained_run, make_loco_cfg):
    env = LocoEnv(make_loco_cfg(2, clean=False, seed=3))
    onnx_policy = load_policy(exported, batch=2)
    torch_policy = load_policy(trained_run, batch=2)
    pt_policy = load_policy(exported / "policy.pt", batch=2)
    assert isinstance(onnx_policy, OnnxPolicy)
    assert isinstance(torch_policy, TorchPolicy) and isinstance(pt_policy, TorchPolicy)
    int8_policy = load_policy(exported / "policy_int8.onnx", batch=2)
    obs = env.get_observations()
    worst = worst_int8 = 0.0
    for _ in range(50):
        a_onnx = onnx_policy.act(obs["actor"])
        a_torch = torch_policy.act(obs["actor"])
        a_pt = pt_policy.act(obs["actor"])
        a_int8 = int8_policy.act(obs["actor"])
        assert a_onnx.shape == (2, 12)
        worst = max(worst, float((a_onnx - a_torch).abs().max()), float((a_pt - a_torch).abs().max()))
        worst_int8 = max(worst_int8, float((a_int8 - a_torch).abs().max()))
        obs, _, _, _ = env.step(a_onnx)
    assert worst <= 1e-5
    assert 0.0 < worst_int8 <= 0.05  # int8 weights: close on the task's own observations, not equal
    np.testing.assert_allclose(onnx_policy.h, torch_policy.h.numpy(), atol=1e-5)


def test_hidden_state_is_carried(exported):
    policy = TorchOnnxPolicy(exported / "policy.onnx", batch=1)
    obs = torch.full((1, 45), 0.5)
    first = policy.act(obs)
    assert np.abs(policy.h).max() > 0
    second = policy.act(obs)
    assert not torch.allclose(first, second)  # same input, different memory
    policy.reset()
    torch.testing.assert_close(policy.act(obs), first)


def test_onnx_reset_mask_clears_only_those_rows(exported):
    policy = TorchOnnxPolicy(exported / "policy.onnx", batch=3)
    policy.act(torch.randn(3, 45, generator=torch.Generator().manual_seed(0)))
    policy.reset(torch.tensor([False, True, False]))
    assert (policy.h[:, 1] == 0).all() and (policy.c[:, 1] == 0).all()
    assert (policy.h[:, 0] != 0).any() and (policy.h[:, 2] != 0).any()


def test_torch_policy_reset_after_act(trained_run):
    policy = TorchPolicy(trained_run, batch=2)
    policy.act(torch.zeros(2, 45))
    policy.reset(torch.tensor([True, False]))
    assert (policy.h[:, 0] == 0).all()
    policy.reset()
    assert (policy.h == 0).all()


def test_policy_input_checks(exported, tmp_path):
    policy = TorchOnnxPolicy(exported / "policy.onnx", batch=1)
    with pytest.raises(ReasanError, match="non-finite observation"):
        policy.act(torch.full((1, 45), float("nan")))
    with pytest.raises(ReasanError, match="expects 45 observations but the nav task gives 60"):
        policy.check_obs_dim(60, "the nav task")
    policy.check_obs_dim(45, "the loco task")
    with pytest.raises(ReasanError, match="not found"):
        TorchOnnxPolicy(tmp_path / "missing.onnx")
    with pytest.raises(ReasanError, match="not found"):
        load_policy(tmp_path / "missing_run")
    # an ONNX file without reasan metadata
    bare = onnx.load(str(exported / "policy.onnx"))
    del bare.metadata_props[:]
    onnx.save(bare, str(tmp_path / "bare.onnx"))
    with pytest.raises(ReasanError, match="no reasan metadata"):
        TorchOnnxPolicy(tmp_path / "bare.onnx")


def test_export_run_rejects_unknown_family(checkpoint_path, tmp_path):
    ckpt = torch.load(checkpoint_path, weights_only=False)
    ckpt["infos"]["family"] = "arm"
    bad = tmp_path / "run" / "model_0.pt"
    bad.parent.mkdir()
    torch.save(ckpt, bad)
    with pytest.raises(ReasanError, match="no exporter for task family 'arm'"):
        export_run(bad.parent, tmp_path / "out")
    assert not (tmp_path / "out" / "policy.onnx").exists()


def test_export_run_rejects_loco_weights_labelled_nav(checkpoint_path, tmp_path):
    ckpt = torch.load(checkpoint_path, weights_only=False)
    ckpt["infos"]["family"] = "nav"
    bad = tmp_path / "run" / "model_0.pt"
    bad.parent.mkdir()
    torch.save(ckpt, bad)
    with pytest.raises(ReasanError, match="family 'nav' holds a AgentCfg agent config where RayAgentCfg"):
        export_run(bad.parent, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_onnx_policy_with_two_lstm_layers(tmp_path, make_loco_cfg):
    from reasan.tasks.registry import get_task
    from reasan.train.runner import Trainer

    task = get_task("loco")
    env_cfg = make_loco_cfg(4, clean=True)
    agent_cfg = task.agent_cfg()
    agent_cfg.model.rnn_num_layers = 2
    trainer = Trainer(task, env_cfg, agent_cfg, task.make_env(env_cfg), tmp_path / "run", device="cpu")
    trainer.save(0)
    summary = export_run(tmp_path / "run", tmp_path / "out")
    assert summary["parity_max_abs_error"] <= PARITY_TOLERANCE  # export itself is fine
    policy = TorchOnnxPolicy(tmp_path / "out" / "policy.onnx", batch=2)
    assert policy.act(torch.zeros(2, 45)).shape == (2, 12)


def test_export_averages_the_last_checkpoints_of_a_run(checkpoint_path, tmp_path):
    """--average N exports the mean of the actor weights of the run's last N checkpoints."""
    ckpt = torch.load(checkpoint_path, weights_only=False)
    run = tmp_path / "run"
    run.mkdir()
    states = []
    for it, shift in ((3, 0.0), (4, 0.01), (5, 0.03)):  # model_3 falls outside the last two
        c = dict(ckpt, iter=it)
        c["actor_state_dict"] = {k: v * (1 + shift) if v.is_floating_point() else v for k, v in ckpt["actor_state_dict"].items()}
        torch.save(c, run / f"model_{it}.pt")
        states.append(c["actor_state_dict"])
    summary = export_run(run, tmp_path / "out", average=2)
    assert summary["averaged_checkpoints"] == ["model_4.pt", "model_5.pt"] and "checkpoint_sha256" not in summary
    weights = torch.load(tmp_path / "out" / "policy.pt", weights_only=False)["actor_state_dict"]
    for key, value in weights.items():
        if value.is_floating_point():
            torch.testing.assert_close(value, (states[1][key] + states[2][key]) / 2)
    with pytest.raises(ReasanError, match="holds 3 checkpoint"):
        export_run(run, tmp_path / "out2", average=4)
    with pytest.raises(ReasanError, match="needs a run folder"):
        export_run(run / "model_5.pt", tmp_path / "out3", average=2)
