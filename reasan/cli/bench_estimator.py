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
from reasan.cli.bench_pipeline import PinnedCore, utc_now
from reasan.deploy.estimator import episode_start_state, run_step
from reasan.deploy.model_check import check_family
from reasan.errors import ReasanError
from reasan.estimator.dataset import ShardDataset
from reasan.estimator.loss import conservative_loss
from reasan.interface import ESTIMATOR_INPUTS, GRID_RANGE_M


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
    session = onnx_session(path, num_threads=1)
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


class _Runner:
    """One exported estimator under test: its full-history session and, where its folder has one, its one-tick
    graph with that graph's state; collects predictions and ms per call of both. Only the full graph's rays are
    scored: the step graph's equal them on the same history (checked at export), and it is timed here on each
    sample's newest frame in turn."""

    def __init__(self, path: Path):
        self.path = path
        self.session, self.meta = estimator_session(path)
        step = path.with_name(ESTIMATOR_STEP_FILE)
        self.step = onnx_session(step, num_threads=1) if step.is_file() else None
        self.state = None
        self.preds, self.ms, self.step_ms = [], [], []

    def __call__(self, grid: np.ndarray, imu: np.ndarray) -> None:
        """grid (1, 15, 30, 180) normalised, imu (1, 15, 6): the full graph on the history, then the step graph
        on its newest frame."""
        start = time.perf_counter()
        (pred,) = self.session.run(["rays"], {"grid": grid, "imu": imu})
        self.ms.append((time.perf_counter() - start) * 1e3)
        self.preds.append(pred[0])
        if self.step is not None:
            if self.state is None:
                self.state = episode_start_state(self.step, imu[:, -1])
            start = time.perf_counter()
            _, self.state = run_step(self.step, grid[:, -1], imu[:, -1], self.state)
            self.step_ms.append((time.perf_counter() - start) * 1e3)

    def row(self, target: torch.Tensor) -> dict:
        pred = torch.from_numpy(np.stack(self.preds))
        median_ms, p99_ms = _stats(self.ms)
        step_ms = _stats(self.step_ms) if self.step_ms else (None, None)
        return {
            "model": str(self.path), "variant": self.meta.get("variant"), "frames": len(self.preds),
            "conservative_loss": float(conservative_loss(pred, target)),
            "mae_m": float((pred - target).abs().mean()) * GRID_RANGE_M,
            "median_ms": median_ms, "p99_ms": p99_ms, "step_median_ms": step_ms[0], "step_p99_ms": step_ms[1],
        }


def bench_estimator(models: list[Path], data: Path, limit: int | None = None, cpu: int | None = None) -> dict:
    """Every model in ``models`` (folders or .onnx files) on the same frames; the first is the reference.
    Pinned to core ``cpu`` (default: the last allowed one) while timing. The models take turns frame by frame,
    so that their timings come from the same minutes (this CPU's speed drifts by more than 2x between hours on
    a shared host) and their ratios hold."""
    pin = PinnedCore(cpu)  # one-line errors before any work
    runners = [_Runner(resolve_model_file(m, "estimator", "onnx")) for m in models]
    dataset = ShardDataset(shard_folder(data))
    frames = evaluation_frames(len(dataset), limit)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    targets = []
    try:
        with pin:
            for i in frames:
                grid, imu, rays = (x.numpy()[None] for x in dataset[int(i)])
                for runner in runners:
                    runner(grid, imu)
                targets.append(rays[0])
    finally:
        torch.set_num_threads(threads)
    target = torch.from_numpy(np.stack(targets))
    rows = [runner.row(target) for runner in runners]
    ref = rows[0]
    for row in rows:
        row["loss_vs_first"] = row["conservative_loss"] / ref["conservative_loss"]
        row["mae_vs_first"] = row["mae_m"] / ref["mae_m"]
    return {"date": utc_now(), "data": str(shard_folder(data)), "frames": len(frames), "onnxruntime": ort.__version__,
            "cpu": pin.label, "models": rows}


def print_estimator(r: dict) -> None:
    print(f"estimator accuracy and latency on {r['frames']} frames of {r['data']}, {r['date']}: ONNX Runtime "
          f"{r['onnxruntime']}, batch 1, 1 intra-op thread, pinned to {r['cpu']}")
    print(f"{'model':<40} {'variant':<8} {'cons. loss':>10} {'x first':>8} {'MAE m':>7} {'x first':>8} "
          f"{'median ms':>10} {'p99 ms':>7} {'tick ms':>8} {'p99':>7}")
    fmt = lambda x: f"{x:.3f}" if x is not None else "-"  # noqa: E731
    for m in r["models"]:
        print(f"{m['model']:<40} {m['variant'] or '?':<8} {m['conservative_loss']:>10.4f} {m['loss_vs_first']:>8.3f} "
              f"{m['mae_m']:>7.3f} {m['mae_vs_first']:>8.3f} {m['median_ms']:>10.3f} {m['p99_ms']:>7.3f} "
              f"{fmt(m['step_median_ms']):>8} {fmt(m['step_p99_ms']):>7}")
    print("median/p99 ms: the full-history graph per call; tick ms: the one-tick graph (estimator_step.onnx, what "
          "the pipeline runs) per 50 Hz tick")
