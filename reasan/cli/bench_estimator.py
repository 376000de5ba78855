"""reasan-bench estimator: accuracy and latency of exported estimators on the same validation frames.

Each model runs as deployed (ONNX Runtime, batch 1, one intra-op thread) over the frames of a shard folder;
the figures are the validation conservative loss, the mean absolute ray error in metres and the median and
p99 ms per call, so that a narrower or quantised export is judged against the float reference beside it.
Accuracy comes from the full-history graph (estimator.onnx); where the export also has the one-tick graph
(estimator_step.onnx, the one the pipeline runs; parity-checked against it at export), its ms per tick over
the same frames are printed too.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from reasan.artifacts import ESTIMATOR_STEP_FILE, onnx_session, resolve_model_file, session_metadata
from reasan.cli.bench_pipeline import PinnedCore
from reasan.deploy.model_check import check_family
from reasan.errors import ReasanError
from reasan.estimator.dataset import ShardDataset
from reasan.estimator.loss import conservative_loss
from reasan.interface import ESTIMATOR_INPUTS, ESTIMATOR_STEP_INPUTS, ESTIMATOR_STEP_OUTPUTS, GRID_RANGE_M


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


def _one_thread_session(path: Path) -> ort.InferenceSession:
    options = ort.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    return onnx_session(path, options)


def estimator_session(path: Path) -> tuple[ort.InferenceSession, dict]:
    """A one-thread session of an exported estimator and its metadata; one-line error for any other model."""
    session = _one_thread_session(path)
    meta = session_metadata(session)
    check_family(meta.get("family"), "estimator", path, "reasan-bench estimator")
    if {i.name for i in session.get_inputs()} != set(ESTIMATOR_INPUTS):
        raise ReasanError(f"{str(path)!r} is not a full-history estimator graph (inputs {ESTIMATOR_INPUTS}); give the "
                          f"exported folder or its estimator.onnx")
    return session, meta


def _stats(ms: list[float]) -> tuple[float, float]:
    """(median, p99) ms without the first call (ONNX Runtime allocates on it)."""
    kept = ms[1:] or ms
    return float(np.median(kept)), float(np.percentile(kept, 99))


def time_step_graph(path: Path, data: ShardDataset, frames: np.ndarray) -> tuple[float, float]:
    """(median, p99) ms per tick of a one-tick graph fed the newest frame of each sample, carrying its state."""
    session = _one_thread_session(path)
    state = np.zeros([int(d) for d in next(i.shape for i in session.get_inputs() if i.name == ESTIMATOR_STEP_INPUTS[2])], np.float32)
    ms = []
    for n, i in enumerate(frames):
        grid, imu, _ = (x.numpy() for x in data[int(i)])
        feeds = dict(zip(ESTIMATOR_STEP_INPUTS, (grid[None, -1], imu[None, -1], state, np.full(1, float(n == 0), np.float32))))
        start = time.perf_counter()
        _, state = session.run(list(ESTIMATOR_STEP_OUTPUTS), feeds)
        ms.append((time.perf_counter() - start) * 1e3)
    return _stats(ms)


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
    step = path.with_name(ESTIMATOR_STEP_FILE)
    step_ms = time_step_graph(step, data, frames) if step.is_file() else (None, None)
    median_ms, p99_ms = _stats(ms)
    return {
        "model": str(path), "variant": meta.get("variant"), "frames": len(frames),
        "conservative_loss": float(conservative_loss(pred, target)),
        "mae_m": float((pred - target).abs().mean()) * GRID_RANGE_M,
        "median_ms": median_ms, "p99_ms": p99_ms, "step_median_ms": step_ms[0], "step_p99_ms": step_ms[1],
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
          f"{'median ms':>10} {'p99 ms':>7} {'tick ms':>8} {'p99':>7}")
    fmt = lambda x: f"{x:.3f}" if x is not None else "-"  # noqa: E731
    for m in r["models"]:
        print(f"{m['model']:<40} {m['variant'] or '?':<8} {m['conservative_loss']:>10.4f} {m['loss_vs_first']:>8.3f} "
              f"{m['mae_m']:>7.3f} {m['mae_vs_first']:>8.3f} {m['median_ms']:>10.3f} {m['p99_ms']:>7.3f} "
              f"{fmt(m['step_median_ms']):>8} {fmt(m['step_p99_ms']):>7}")
    print("median/p99 ms: the full-history graph per call; tick ms: the one-tick graph (estimator_step.onnx, what "
          "the pipeline runs) per 50 Hz tick")
