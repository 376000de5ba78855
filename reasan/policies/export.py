"""Export a trained actor to ONNX with metadata, parity-checked: loco (obs, h_in, c_in -> actions, h_out,
c_out), shield and nav (proprio_obs, ray_obs, h_in, c_in -> actions, h_out, c_out); plus its int8 copy."""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import torch

from reasan.artifacts import METADATA_KEY, policy_checkpoints, sha256_file
from reasan.deploy.metadata import ROBOT_METADATA
from reasan.deploy.model_folder import check_replaceable, publish, staging_folder
from reasan.interface import STATE_INPUTS
from reasan.policies.quantize import add_int8
from reasan.policies.runners import build_actor
from reasan.errors import ReasanError
from reasan.train.checkpoint import latest_checkpoint, load_checkpoint

PARITY_TOLERANCE = 5e-5
"""Max abs difference allowed between torch and ONNX Runtime over a rollout: float32 rounding of outputs of a few
m/s over 50 LSTM steps is a few 1e-5."""


def export_onnx(actor, path: Path, metadata: dict) -> None:
    """Write the actor's deterministic recurrent step as ONNX with a dynamic batch axis.

    Inputs are the wrapper's observation tensors (batch first) and h_in, c_in (num_layers, batch, hidden)."""
    wrapper = actor.as_onnx().eval().cpu()
    axes = {name: ({1: "batch"} if name in STATE_INPUTS else {0: "batch"}) for name in wrapper.input_names}
    axes.update({name: ({1: "batch"} if name in ("h_out", "c_out") else {0: "batch"}) for name in wrapper.output_names})
    with warnings.catch_warnings():  # the TorchScript exporter warns about deprecation and LSTM batch sizes
        warnings.simplefilter("ignore")
        torch.onnx.export(wrapper, wrapper.get_dummy_inputs(), str(path), input_names=wrapper.input_names,
                          output_names=wrapper.output_names, opset_version=17, dynamo=False, dynamic_axes=axes)
    model = onnx.load(str(path))
    entry = model.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, json.dumps(metadata)
    onnx.save(model, str(path))


def rollout_parity(actor, onnx_path: Path, steps: int = 50, batch: int = 4, seed: int = 0) -> float:
    """Max abs difference of actions and hidden states between the torch actor and ONNX Runtime
    over ``steps`` recurrent steps on random observations (every non-state input of the wrapper): N(0, 1), but rays
    U(0, 1), their normalised range (far outside it, outputs and their rounding grow without meaning)."""
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    wrapper = actor.as_onnx().eval().cpu()
    dims = {name: int(x.shape[-1]) for name, x in zip(wrapper.input_names, wrapper.get_dummy_inputs())
            if name not in STATE_INPUTS}
    rng = np.random.default_rng(seed)
    hidden = np.zeros((wrapper.num_layers, batch, wrapper.hidden_size), np.float32)
    h_t, c_t = torch.from_numpy(hidden), torch.from_numpy(hidden)
    h_o, c_o = hidden, hidden
    worst = 0.0
    with torch.inference_mode():
        for _ in range(steps):
            feeds = {name: (rng.random((batch, dim)) if "ray" in name else rng.standard_normal((batch, dim)))
                     .astype(np.float32) for name, dim in dims.items()}
            a_t, h_t, c_t = wrapper(*(torch.from_numpy(v) for v in feeds.values()), h_t, c_t)
            a_o, h_o, c_o = session.run(None, {**feeds, "h_in": h_o, "c_in": c_o})
            worst = max(worst, *(float(np.abs(x.numpy() - y).max()) for x, y in ((a_t, a_o), (h_t, h_o), (c_t, c_o))))
    return worst


def averaged_checkpoint(run: Path, count: int) -> tuple[Path, dict, list[str]]:
    """(newest path, checkpoint, names): the newest of a run folder's last ``count`` checkpoints with its actor weights
    replaced by their mean over those checkpoints (an average of iterates: the student of a short imitation run swings
    from checkpoint to checkpoint, docs/results.md)."""
    run = Path(run)
    if not run.is_dir():
        raise ReasanError(f"--average needs a run folder of checkpoints, not {str(run)!r}")
    found = policy_checkpoints(run)
    if len(found) < count:
        raise ReasanError(f"--average {count}: {str(run)!r} holds {len(found)} checkpoint(s); lower --average")
    paths = found[-count:]
    ckpts = [load_checkpoint(path) for path in paths]
    newest = ckpts[-1]
    for path, ckpt in zip(paths, ckpts):
        if ckpt["infos"]["task"] != newest["infos"]["task"] or ckpt["actor_state_dict"].keys() != newest["actor_state_dict"].keys():
            raise ReasanError(f"--average: {path.name} is not of the same task and network as {paths[-1].name}")
    state = newest["actor_state_dict"]
    newest["actor_state_dict"] = {k: (torch.stack([c["actor_state_dict"][k].float() for c in ckpts]).mean(0).to(v.dtype)
                                      if v.is_floating_point() else v) for k, v in state.items()}
    return paths[-1], newest, [path.name for path in paths]


def export_run(run: Path, out_dir: Path, force: bool = False, average: int = 1) -> dict:
    """Export a run's latest (or given) checkpoint to ``out_dir``: policy.onnx, its int8 copy policy_int8.onnx
    (reasan.policies.quantize), policy.pt (actor weights without optimizer state) and export.json, written beside
    it, parity-checked and then swapped in whole (reasan.deploy.model_folder); raise if ONNX and torch disagree, or
    if ``out_dir`` holds anything an earlier export did not write. The summary lists the files ``replaced`` and
    ``dropped`` (those of the earlier export that this one does not write)."""
    if average > 1:
        ckpt_path, ckpt, averaged = averaged_checkpoint(run, average)
    else:
        ckpt_path = latest_checkpoint(run)
        ckpt, averaged = load_checkpoint(ckpt_path), []
    infos = ckpt["infos"]
    family = infos["family"]
    if family not in ROBOT_METADATA:
        raise ReasanError(f"no exporter for task family {family!r}; known: {', '.join(ROBOT_METADATA)}")
    actor = build_actor(infos, ckpt["actor_state_dict"])
    family_metadata = ROBOT_METADATA[family](infos)  # before any file is written: it validates the interface
    wrapper = actor.as_onnx()
    obs_dim = sum(int(x.shape[-1]) for name, x in zip(wrapper.input_names, wrapper.get_dummy_inputs())
                  if name not in STATE_INPUTS)
    out_dir = Path(out_dir)
    check_replaceable(out_dir, family, infos["task"], force, source=ckpt_path)
    metadata = {
        "task": infos["task"], "family": family, "iteration": int(ckpt["iter"]),
        "total_env_steps": int(infos.get("total_env_steps", 0)), "train_seconds": float(infos.get("train_seconds", 0.0)),
        "obs_dim": obs_dim, "num_actions": int(infos["num_actions"]),
        "rnn_hidden_dim": int(infos["agent_cfg"]["model"]["rnn_hidden_dim"]),
        **family_metadata,
    }
    if averaged:  # weights of no single checkpoint: an upper module trains against the exported policy.pt
        metadata["averaged_checkpoints"] = averaged
    else:  # an upper module trained against the run's checkpoint matches
        metadata["checkpoint_sha256"] = sha256_file(ckpt_path)
    staged = staging_folder(out_dir)
    try:
        onnx_path = staged / "policy.onnx"
        export_onnx(actor, onnx_path, metadata)
        error = rollout_parity(actor, onnx_path)
        if error > PARITY_TOLERANCE:
            raise ReasanError(f"ONNX and torch differ by {error:.2e} > {PARITY_TOLERANCE:g} over a 50-step rollout; "
                              f"export rejected, {str(out_dir)!r} left as it was")
        int8_error = add_int8(staged)
        weights = {"actor_state_dict": actor.state_dict(), "iter": int(ckpt["iter"]),
                   "infos": {k: v for k, v in infos.items() if k != "env_state"}}
        torch.save(weights, staged / "policy.pt")
        return publish(staged, out_dir, {"checkpoint": str(ckpt_path), "parity_max_abs_error": error,
                                         "int8_relative_error": int8_error, **metadata})
    finally:
        shutil.rmtree(staged, ignore_errors=True)
