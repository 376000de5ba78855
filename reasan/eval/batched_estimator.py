"""The exteroceptive estimator for a batch of worlds, with the deployed pipeline's input histories."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from reasan.artifacts import resolve_model_file
from reasan.deploy.history import SensorHistory
from reasan.errors import ReasanError
from reasan.eval.systems import _how
from reasan.interface import GRID_RANGE_M, NUM_RAYS


class BatchedEstimator:
    """The exteroceptive estimator for N worlds: grid (N, 30, 180) m + gravity, gyro (N, 3) -> rays (N, 180),
    with the Pipeline's histories (15 frames oldest first; grids zero-padded, IMU padded with the first frame).
    ``path``: an estimator.pt export or trainer checkpoint (torch, batched), an .onnx (ONNX Runtime, one row at a
    time) or a folder holding estimator.pt / estimator.onnx."""

    def __init__(self, path: Path, num_worlds: int):
        path = Path(path)
        if path.is_dir():  # torch first: it runs all worlds in one batch
            try:
                path = resolve_model_file(path, "estimator", "torch")
            except ReasanError:
                try:
                    path = resolve_model_file(path, "estimator", "onnx")
                except ReasanError:
                    raise ReasanError(f"estimator folder {str(path)!r} holds no estimator.pt, best.pt, last.pt or "
                                      f"estimator.onnx; {_how('estimator', str(path))}") from None
        self.path = path
        self.session = None
        self.grid_scale_m = GRID_RANGE_M
        if path.suffix == ".onnx":
            from reasan.deploy.estimator import OnnxEstimator

            onnx_estimator = OnnxEstimator(path, num_threads=1)  # checks family, inputs and outputs
            if onnx_estimator.streaming:
                raise ReasanError(f"{str(path)!r} is the estimator's one-tick graph; the batched evaluation runs the "
                                  f"full-history one: give {str(path.with_name('estimator.onnx'))!r} or the folder")
            self.session = onnx_estimator.session
        else:
            from reasan.estimator.model import build_estimator
            from reasan.estimator.trainer import load_weights

            try:
                ckpt = torch.load(path, map_location="cpu", weights_only=True)
            except Exception as err:  # noqa: BLE001
                raise ReasanError(f"cannot read estimator {str(path)!r} ({type(err).__name__})") from None
            if not isinstance(ckpt, dict) or "variant" not in ckpt or "model" not in ckpt:
                raise ReasanError(f"{str(path)!r} is not an estimator checkpoint or estimator.pt export")
            ckpt.setdefault("path", str(path))
            self.model = build_estimator(ckpt["variant"])
            load_weights(self.model, ckpt, ckpt["variant"])
            self.model.eval()
        self.history = SensorHistory(num_worlds, self.grid_scale_m)

    def reset(self) -> None:
        self.history.reset()

    @torch.inference_mode()
    def __call__(self, grid_m: torch.Tensor, gravity: torch.Tensor, gyro: torch.Tensor) -> torch.Tensor:
        imu = torch.cat([gravity, gyro], dim=1).float().cpu()
        self.history.push(grid_m.float().cpu().numpy(), imu.numpy())
        grid, imu = self.history.grid, self.history.imu
        if self.session is None:
            rays = self.model(torch.from_numpy(grid), torch.from_numpy(imu))
        else:
            rows = [self.session.run(["rays"], {"grid": grid[i:i + 1], "imu": imu[i:i + 1]})[0]
                    for i in range(grid.shape[0])]
            rays = torch.from_numpy(np.concatenate(rows)).reshape(-1, NUM_RAYS)
        if not bool(torch.isfinite(rays).all()):
            raise ReasanError(f"the estimator {str(self.path)!r} produced non-finite rays")
        return rays.float()
