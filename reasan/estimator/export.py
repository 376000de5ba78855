"""Export a trained estimator to ONNX, parity-checked against torch, with a JSON metadata entry under key
"reasan" that tells a deployment how to feed it. Two graphs of the same weights:

* ``estimator.onnx``, the whole history: grid [1,15,30,180], imu [1,15,6] -> rays [1,180];
* ``estimator_step.onnx``, one tick with the frame encodings kept as a state (reasan.estimator.streaming):
  grid [1,30,180], imu [1,6], lidar_in [1,180,14,16], motion_in [1,14,16] -> rays [1,180], lidar_out,
  motion_out. The deployed pipeline runs this one; it encodes one frame per tick instead of 15.
"""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import torch
import torch.nn as nn

from reasan.artifacts import ESTIMATOR_STEP_FILE, KIND_FILES, METADATA_KEY
from reasan.deploy.model_folder import check_replaceable, publish, staging_folder
from reasan.errors import ReasanError
from reasan.deploy.estimator import episode_start_state, run_step
from reasan.deploy.history import SensorHistory
from reasan.estimator import streaming
from reasan.estimator.model import build_estimator
from reasan.estimator.trainer import BEST, load_estimator_checkpoint, load_weights
from reasan.interface import (
    ESTIMATOR_INPUTS, ESTIMATOR_OUTPUTS, ESTIMATOR_STATE_FRAME_AXIS, ESTIMATOR_STATE_INPUTS, ESTIMATOR_STATE_OUTPUTS,
    ESTIMATOR_STEP_INPUTS, ESTIMATOR_STEP_OUTPUTS, GRID_ELEVATION_BINS, GRID_RANGE_M, HISTORY_FRAMES, IMU_DIM,
    IMU_LAYOUT, NUM_RAYS,
)

OPSET = 17
PARITY_TOLERANCE = 1e-4
"""Max abs difference (normalised ray units) allowed between torch and ONNX Runtime."""
FULL_FILE, STEP_FILE = KIND_FILES["estimator"][0], ESTIMATOR_STEP_FILE
PARITY_TICKS = 20
"""Ticks of the step graph checked against the full network (more than a history, from an episode start)."""


def estimator_metadata(variant: str, epochs: int, val_loss: float) -> dict:
    """What a deployment needs to build the inputs and read the output, plus the model's provenance."""
    return {
        "family": "estimator", "variant": variant, "history_frames": HISTORY_FRAMES, "history_order": "oldest_first",
        "grid_shape": [GRID_ELEVATION_BINS, NUM_RAYS], "grid_scale_m": GRID_RANGE_M,
        "grid_padding": "zeros before the episode's first frame",
        "imu_layout": list(IMU_LAYOUT), "imu_padding": "the episode's first frame",
        "num_rays": NUM_RAYS, "ray_scale_m": GRID_RANGE_M, "ray_azimuth_deg": "-180 + 2k, k = 0..179",
        "epochs": epochs, "val_loss": val_loss,
    }


def step_metadata(metadata: dict) -> dict:
    """The full graph's metadata plus what a runtime needs to carry the step graph's state."""
    return {**metadata, "graph": "step", "state_inputs": list(ESTIMATOR_STATE_INPUTS),
            "state_outputs": list(ESTIMATOR_STATE_OUTPUTS), "state_shapes": [[1, *s] for s in streaming.STATE_SHAPES],
            "state_frame_axis": ESTIMATOR_STATE_FRAME_AXIS,
            "episode_start": "run once on a zero grid and the first IMU reading from a zero state; repeat the newest "
                             "frame of each state output along state_frame_axis as the state; then run the tick"}


def _dummy_inputs(rng: np.random.Generator) -> dict[str, np.ndarray]:
    return {"grid": rng.uniform(0.0, 1.0, (1, HISTORY_FRAMES, GRID_ELEVATION_BINS, NUM_RAYS)).astype(np.float32),
            "imu": rng.standard_normal((1, HISTORY_FRAMES, IMU_DIM)).astype(np.float32)}


def _write_onnx(module: nn.Module, inputs: tuple[torch.Tensor, ...], path: Path, input_names, output_names,
                metadata: dict) -> None:
    with warnings.catch_warnings():  # the TorchScript exporter warns about its deprecation and shape checks
        warnings.simplefilter("ignore")
        torch.onnx.export(module, inputs, str(path), input_names=list(input_names), output_names=list(output_names),
                          opset_version=OPSET, dynamo=False)
    proto = onnx.load(str(path))
    entry = proto.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, json.dumps(metadata)
    onnx.save(proto, str(path))


def export_onnx(model: nn.Module, path: Path, metadata: dict) -> None:
    """Write ``model`` (eval mode, CPU) as the full-history ONNX graph, static batch-1 shapes, with the metadata entry."""
    model = model.eval().cpu()
    inputs = tuple(torch.from_numpy(v) for v in _dummy_inputs(np.random.default_rng(0)).values())
    _write_onnx(model, inputs, path, ESTIMATOR_INPUTS, ESTIMATOR_OUTPUTS, metadata)


def export_step_onnx(model: nn.Module, path: Path, metadata: dict) -> None:
    """Write ``model`` (eval mode, CPU) as the one-tick streaming graph (reasan.estimator.streaming)."""
    step = streaming.StreamingEstimator(model.eval().cpu())
    inputs = (torch.rand(1, GRID_ELEVATION_BINS, NUM_RAYS), torch.randn(1, IMU_DIM),
              *(torch.rand(1, *shape) for shape in streaming.STATE_SHAPES))
    _write_onnx(step, inputs, path, ESTIMATOR_STEP_INPUTS, ESTIMATOR_STEP_OUTPUTS, step_metadata(metadata))


def onnx_parity(model: nn.Module, onnx_path: Path, trials: int = 4, seed: int = 0) -> float:
    """Max abs difference between torch (eval) and ONNX Runtime outputs over ``trials`` random inputs."""
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    model = model.eval().cpu()
    rng = np.random.default_rng(seed)
    worst = 0.0
    with torch.inference_mode():
        for _ in range(trials):
            feeds = _dummy_inputs(rng)
            expected = model(*(torch.from_numpy(v) for v in feeds.values())).numpy()
            (got,) = session.run(list(ESTIMATOR_OUTPUTS), feeds)
            worst = max(worst, float(np.abs(expected - got).max()))
    return worst


def step_parity(model: nn.Module, step_path: Path, ticks: int = PARITY_TICKS, seed: int = 0) -> float:
    """Max abs difference between the step graph on ONNX Runtime, fed tick by tick from an episode start
    with its own state, and torch's full network on the same 15-frame histories (reasan.deploy.history)."""
    session = ort.InferenceSession(str(step_path), providers=["CPUExecutionProvider"])
    model = model.eval().cpu()
    rng = np.random.default_rng(seed)
    history = SensorHistory(1)
    state = None
    worst = 0.0
    with torch.inference_mode():
        for _ in range(ticks):
            grid_m = rng.uniform(0.0, GRID_RANGE_M, (1, GRID_ELEVATION_BINS, NUM_RAYS)).astype(np.float32)
            imu = rng.standard_normal((1, IMU_DIM)).astype(np.float32)
            history.push(grid_m, imu)
            expected = model(torch.from_numpy(history.grid), torch.from_numpy(history.imu)).numpy()
            state = episode_start_state(session, imu) if state is None else state
            got, state = run_step(session, grid_m / history.grid_scale_m, imu, state)
            worst = max(worst, float(np.abs(expected - got).max()))
    return worst


def export_estimator(checkpoint: Path, out_dir: Path, tolerance: float = PARITY_TOLERANCE, force: bool = False) -> dict:
    """Export a run's ``best.pt`` (or the given checkpoint file) to ``out_dir``: estimator.onnx,
    estimator_step.onnx, estimator.pt (weights, variant and metadata; no optimizer state) and export.json,
    staged beside ``out_dir`` and swapped in whole (reasan.deploy.model_folder). Nothing changes if either
    graph on ONNX Runtime differs from torch by more than ``tolerance``. Returns the summary with
    ``replaced`` and ``dropped`` files."""
    checkpoint = Path(checkpoint)
    ckpt = load_estimator_checkpoint(checkpoint / BEST if checkpoint.is_dir() else checkpoint)
    model = build_estimator(ckpt["variant"])
    load_weights(model, ckpt, ckpt["variant"])
    metadata = estimator_metadata(ckpt["variant"], int(ckpt["epoch"]), float(ckpt["val_loss"]))
    out_dir = Path(out_dir)
    check_replaceable(out_dir, "estimator", "estimator", force, source=checkpoint)
    staged = staging_folder(out_dir)
    try:
        export_onnx(model, staged / FULL_FILE, metadata)
        export_step_onnx(model, staged / STEP_FILE, metadata)
        errors = {FULL_FILE: onnx_parity(model, staged / FULL_FILE), STEP_FILE: step_parity(model, staged / STEP_FILE)}
        for name, error in errors.items():
            if error > tolerance:
                raise ReasanError(f"{name} on ONNX Runtime and torch differ by {error:.2e} > {tolerance:g} on random "
                                  f"inputs; export rejected, {str(out_dir)!r} left as it was")
        torch.save({"variant": ckpt["variant"], "model": model.state_dict(), "metadata": metadata}, staged / "estimator.pt")
        return publish(staged, out_dir, {"checkpoint": ckpt["path"], "parity_max_abs_error": max(errors.values()),
                                         "step_parity_max_abs_error": errors[STEP_FILE], "opset": OPSET,
                                         "task": "estimator", **metadata})
    finally:
        shutil.rmtree(staged, ignore_errors=True)
