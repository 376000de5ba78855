"""reasan-bench estimator: accuracy and latency of exported estimators on the same validation frames.

Each model runs as deployed (ONNX Runtime, batch 1, one intra-op thread) over the frames of a shard folder;
the figures are the validation conservative loss, the mean absolute ray error in metres and the median and
p99 ms per call, so that a narrower or quantised export is judged against the float reference beside it.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from reasan.artifacts import onnx_session, resolve_model_file, session_metadata
from reasan.cli.bench_pipeline import PinnedCore
from reasan.deploy.model_check import check_family
from reasan.errors import ReasanError
from reasan.estimator.dataset import ShardDataset
from reasan.estimator.loss import conservative_loss
from reasan.interface import GRID_RANGE_M


def shard_folder(data: Path) -> Path:
    """``data/val`` when ``data`` is a collection with a val/ split, else ``data`` itself."""
    data = Path(data)
    if (data / "val").is_dir():
        return data / "val"
    if not data.is_dir():
        raise ReasanError(f"--data {str(data)!r} is not a folder; pass a collection (with val/) or a shard folder")
    return data


def evaluation_frames(num_frames: int, limit: int | None) -> np.ndarray:
    """Indices of the frames to evaluate: all, or ``limit`` evenly spaced ones (whole episodes stay spread)."""
    if limit is None or limit >= num_frames:
        return np.arange(num_frames)
    return np.linspace(0, num_frames - 1, limit).round().astype(np.int64)


def estimator_session(path: Path) -> tuple[ort.InferenceSession, dict]:
    """A one-thread session of an exported estimator and its metadata; one-line error for any other model."""
    options = ort.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    session = onnx_session(path, options)
    meta = session_metadata(session)
    check_family(meta.get("family"), "estimator", path, "reasan-bench estimator")
    return session, meta


def evaluate_model(path: Path, session: ort.InferenceSession, meta: dict, data: ShardDataset,
                   frames: np.ndarray) -> dict:
    """Conservative loss and MAE (m) over ``frames`` of ``data``, and ms per call, for one ONNX estimator."""
    preds, targets, ms = [], [], []
    for i in frames:
        grid, imu, rays = (x.numpy()[None] for x in data[int(i)])
        start = time.perf_counter()
        (pred,) = session.run(["rays"], {"grid": grid, "imu": imu})
        ms.append((time.perf_counter() - start) * 1e3)
        preds.append(pred[0])
        targets.append(rays[0])
    pred, target = torch.from_numpy(np.stack(preds)), torch.from_numpy(np.stack(targets))
    return {
        "model": str(path), "variant": meta.get("variant"), "frames": len(frames),
        "conservative_loss": float(conservative_loss(pred, target)),
        "mae_m": float((pred - target).abs().mean()) * GRID_RANGE_M,
        "median_ms": float(np.median(ms[1:] or ms)), "p99_ms": float(np.percentile(ms[1:] or ms, 99)),
    }


def bench_estimator(models: list[Path], data: Path, limit: int | None = None, cpu: int | None = None) -> dict:
    """Every model in ``models`` (folders or .onnx files) on the same frames; the first is the reference.
    Pinned to core ``cpu`` (default: the last allowed one) while timing."""
    pin = PinnedCore(cpu)  # one-line errors before any work
    paths = [resolve_model_file(m, "estimator", "onnx") for m in models]
    sessions = [estimator_session(p) for p in paths]
    dataset = ShardDataset(shard_folder(data))
    frames = evaluation_frames(len(dataset), limit)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with pin:
            rows = [evaluate_model(p, *opened, dataset, frames) for p, opened in zip(paths, sessions)]
    finally:
        torch.set_num_threads(threads)
    ref = rows[0]
    for row in rows:
        row["loss_vs_first"] = row["conservative_loss"] / ref["conservative_loss"]
        row["mae_vs_first"] = row["mae_m"] / ref["mae_m"]
    return {"data": str(shard_folder(data)), "frames": len(frames), "onnxruntime": ort.__version__,
            "cpu": pin.label,
            "models": rows}


def print_estimator(r: dict) -> None:
    print(f"estimator accuracy and latency on {r['frames']} frames of {r['data']}: ONNX Runtime {r['onnxruntime']}, "
          f"batch 1, 1 intra-op thread, pinned to {r['cpu']}")
    print(f"{'model':<40} {'variant':<8} {'cons. loss':>10} {'x first':>8} {'MAE m':>7} {'x first':>8} "
          f"{'median ms':>10} {'p99 ms':>7}")
    for m in r["models"]:
        print(f"{m['model']:<40} {m['variant'] or '?':<8} {m['conservative_loss']:>10.4f} {m['loss_vs_first']:>8.3f} "
              f"{m['mae_m']:>7.3f} {m['mae_vs_first']:>8.3f} {m['median_ms']:>10.3f} {m['p99_ms']:>7.3f}")
