"""Export a trained estimator to ONNX (grid [1,15,30,180], imu [1,15,6] -> rays [1,180]), parity-checked
against torch, with a JSON metadata entry under key "reasan" that tells a deployment how to feed it."""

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

from reasan.artifacts import METADATA_KEY
from reasan.deploy.model_folder import check_replaceable, publish, staging_folder
from reasan.errors import ReasanError
from reasan.estimator.model import build_estimator
from reasan.interface import GRID_ELEVATION_BINS, GRID_RANGE_M, HISTORY_FRAMES, IMU_DIM, NUM_RAYS
from reasan.estimator.trainer import BEST, load_estimator_checkpoint, load_weights

OPSET = 17
PARITY_TOLERANCE = 1e-4
"""Max abs difference (normalised ray units) allowed between torch and ONNX Runtime."""
INPUT_NAMES = ("grid", "imu")
OUTPUT_NAMES = ("rays",)
IMU_LAYOUT = ["projected_gravity"] * 3 + ["ang_vel_rad_s"] * 3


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


def _dummy_inputs(rng: np.random.Generator) -> dict[str, np.ndarray]:
    return {"grid": rng.uniform(0.0, 1.0, (1, HISTORY_FRAMES, GRID_ELEVATION_BINS, NUM_RAYS)).astype(np.float32),
            "imu": rng.standard_normal((1, HISTORY_FRAMES, IMU_DIM)).astype(np.float32)}


def export_onnx(model: nn.Module, path: Path, metadata: dict) -> None:
    """Write ``model`` (eval mode, CPU) as ONNX with static batch-1 shapes and the metadata entry."""
    model = model.eval().cpu()
    inputs = tuple(torch.from_numpy(v) for v in _dummy_inputs(np.random.default_rng(0)).values())
    with warnings.catch_warnings():  # the TorchScript exporter warns about its deprecation and shape checks
        warnings.simplefilter("ignore")
        torch.onnx.export(model, inputs, str(path), input_names=list(INPUT_NAMES), output_names=list(OUTPUT_NAMES),
                          opset_version=OPSET, dynamo=False)
    proto = onnx.load(str(path))
    entry = proto.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, json.dumps(metadata)
    onnx.save(proto, str(path))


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
            (got,) = session.run(list(OUTPUT_NAMES), feeds)
            worst = max(worst, float(np.abs(expected - got).max()))
    return worst


def export_estimator(checkpoint: Path, out_dir: Path, tolerance: float = PARITY_TOLERANCE, force: bool = False) -> dict:
    """Export a run's ``best.pt`` (or the given checkpoint file) to ``out_dir``: estimator.onnx,
    estimator.pt (weights, variant and metadata; no optimizer state) and export.json, staged beside
    ``out_dir`` and swapped in whole (reasan.deploy.model_folder). Nothing changes if ONNX Runtime and
    torch differ by more than ``tolerance``. Returns the summary with ``replaced`` and ``dropped`` files."""
    checkpoint = Path(checkpoint)
    ckpt = load_estimator_checkpoint(checkpoint / BEST if checkpoint.is_dir() else checkpoint)
    model = build_estimator(ckpt["variant"])
    load_weights(model, ckpt, ckpt["variant"])
    metadata = estimator_metadata(ckpt["variant"], int(ckpt["epoch"]), float(ckpt["val_loss"]))
    out_dir = Path(out_dir)
    check_replaceable(out_dir, "estimator", "estimator", force)
    staged = staging_folder(out_dir)
    try:
        export_onnx(model, staged / "estimator.onnx", metadata)
        error = onnx_parity(model, staged / "estimator.onnx")
        if error > tolerance:
            raise ReasanError(f"ONNX and torch differ by {error:.2e} > {tolerance:g} on random inputs; export rejected, "
                              f"{str(out_dir)!r} left as it was")
        torch.save({"variant": ckpt["variant"], "model": model.state_dict(), "metadata": metadata}, staged / "estimator.pt")
        return publish(staged, out_dir, {"checkpoint": ckpt["path"], "parity_max_abs_error": error, "opset": OPSET,
                                         "task": "estimator", **metadata})
    finally:
        shutil.rmtree(staged, ignore_errors=True)
