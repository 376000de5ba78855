"""ONNX export of the main and fast estimators: both graphs (full history, one tick), names, static shapes,
metadata, torch/ONNX Runtime parity, refusal."""

import json

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from reasan.errors import ReasanError
from reasan.estimator.export import export_estimator
from reasan.estimator.model import build_estimator
from reasan.estimator.trainer import CHECKPOINT_FORMAT
from reasan.train.checkpoint import save_atomic


@pytest.fixture(scope="module", params=["main", "fast"])
def checkpoint(tmp_path_factory, request):
    """A checkpoint whose BatchNorm statistics are not the identity (two training-mode passes)."""
    torch.manual_seed(0)
    model = build_estimator(request.param)
    with torch.no_grad():
        for _ in range(2):
            model(torch.rand(4, 15, 30, 180), torch.randn(4, 15, 6))
    path = tmp_path_factory.mktemp("ckpt") / "best.pt"
    save_atomic({"format": CHECKPOINT_FORMAT, "variant": request.param, "epoch": 7, "val_loss": 0.0123,
                 "model": model.eval().state_dict()}, path)
    return path, model, request.param


def test_export_writes_a_matching_onnx_model(checkpoint, tmp_path):
    path, model, variant = checkpoint
    summary = export_estimator(path, tmp_path)
    assert {p.name for p in tmp_path.iterdir()} == {"estimator.onnx", "estimator_step.onnx", "estimator.pt", "export.json"}
    assert summary["parity_max_abs_error"] <= 1e-4 and summary["step_parity_max_abs_error"] <= 1e-4

    proto = onnx.load(str(tmp_path / "estimator.onnx"))
    shapes = {v.name: [d.dim_value for d in v.type.tensor_type.shape.dim] for v in (*proto.graph.input, *proto.graph.output)}
    assert shapes == {"grid": [1, 15, 30, 180], "imu": [1, 15, 6], "rays": [1, 180]}
    assert proto.opset_import[0].version == 17
    meta = json.loads({p.key: p.value for p in proto.metadata_props}["reasan"])
    assert json.loads((tmp_path / "export.json").read_text())["variant"] == variant
    assert meta["family"] == "estimator" and meta["variant"] == variant and meta["history_frames"] == 15
    assert meta["grid_shape"] == [30, 180] and meta["grid_scale_m"] == 3.0
    assert meta["imu_layout"] == ["projected_gravity"] * 3 + ["ang_vel_rad_s"] * 3
    assert meta["epochs"] == 7 and meta["val_loss"] == pytest.approx(0.0123)

    rng = np.random.default_rng(5)
    grid = rng.uniform(0, 1, (1, 15, 30, 180)).astype(np.float32)
    imu = rng.standard_normal((1, 15, 6)).astype(np.float32)
    (rays,) = ort.InferenceSession(str(tmp_path / "estimator.onnx")).run(["rays"], {"grid": grid, "imu": imu})
    with torch.inference_mode():
        expected = model(torch.from_numpy(grid), torch.from_numpy(imu)).numpy()
    assert np.abs(rays - expected).max() <= 1e-4

    weights = torch.load(tmp_path / "estimator.pt", weights_only=True)
    assert weights["variant"] == variant and "optimizer" not in weights


def test_step_graph_carries_the_frame_encodings(checkpoint, tmp_path):
    path, model, variant = checkpoint
    export_estimator(path, tmp_path)
    proto = onnx.load(str(tmp_path / "estimator_step.onnx"))
    shapes = {v.name: [d.dim_value for d in v.type.tensor_type.shape.dim] for v in (*proto.graph.input, *proto.graph.output)}
    assert shapes == {"grid": [1, 30, 180], "imu": [1, 6], "lidar_in": [1, 180, 14, 16], "motion_in": [1, 14, 16],
                      "rays": [1, 180], "lidar_out": [1, 180, 14, 16], "motion_out": [1, 14, 16]}
    meta = json.loads({p.key: p.value for p in proto.metadata_props}["reasan"])
    assert meta["graph"] == "step" and meta["variant"] == variant
    assert meta["state_shapes"] == [[1, 180, 14, 16], [1, 14, 16]] and meta["state_frame_axis"] == -2
    # fed tick by tick from the documented episode start, it gives the full network's rays on the padded history
    session = ort.InferenceSession(str(tmp_path / "estimator_step.onnx"))
    rng = np.random.default_rng(2)
    grids, imus, state = [], [], None
    for tick in range(17):
        grids.append(rng.uniform(0, 1, (30, 180)).astype(np.float32))
        imus.append(rng.standard_normal(6).astype(np.float32))
        if state is None:  # a zero grid and the first IMU reading from a zero state; the newest frames repeated
            _, lidar, motion = session.run(["rays", "lidar_out", "motion_out"], {
                "grid": np.zeros((1, 30, 180), np.float32), "imu": imus[0][None],
                "lidar_in": np.zeros((1, 180, 14, 16), np.float32), "motion_in": np.zeros((1, 14, 16), np.float32)})
            state = np.repeat(lidar[:, :, -1:], 14, axis=2), np.repeat(motion[:, -1:], 14, axis=1)
        rays, *state = session.run(["rays", "lidar_out", "motion_out"], {
            "grid": grids[-1][None], "imu": imus[-1][None], "lidar_in": state[0], "motion_in": state[1]})
        pad = max(15 - len(grids), 0)
        grid = np.stack([np.zeros((30, 180), np.float32)] * pad + grids[-15:])[None]
        imu = np.stack([imus[0]] * pad + imus[-15:])[None]
        with torch.inference_mode():
            expected = model(torch.from_numpy(grid), torch.from_numpy(imu)).numpy()
        assert np.abs(rays - expected).max() <= 1e-4


def test_export_is_refused_when_parity_fails(checkpoint, tmp_path):
    with pytest.raises(ReasanError, match="export rejected"):  # a negative tolerance: any difference, even 0, fails
        export_estimator(checkpoint[0], tmp_path, tolerance=-1.0)
    assert list(tmp_path.iterdir()) == []


def test_export_never_replaces_a_policy_folder_and_reexport_swaps(checkpoint, tmp_path):
    loco = tmp_path / "loco"
    loco.mkdir()
    (loco / "export.json").write_text('{"family": "loco", "task": "loco"}')
    with pytest.raises(ReasanError, match="holds a loco model"):
        export_estimator(checkpoint[0], loco)
    assert [p.name for p in loco.iterdir()] == ["export.json"]
    out = tmp_path / "estimator"
    export_estimator(checkpoint[0], out)
    (out / "card.json").write_text("{}")
    with pytest.raises(ReasanError, match=r"holds what no export wrote \(card.json\)"):
        export_estimator(checkpoint[0], out, force=True)
    (out / "card.json").unlink()
    summary = export_estimator(checkpoint[0], out)
    assert "estimator.onnx" in summary["replaced"] and summary["dropped"] == []
    assert sorted(p.name for p in out.iterdir()) == ["estimator.onnx", "estimator.pt", "estimator_step.onnx", "export.json"]


def test_step_export_leaves_the_network_untouched(tmp_path):
    """Exporting the wrapper once left the network in training mode with BatchNorm statistics overwritten."""
    from reasan.estimator.export import estimator_metadata, export_step_onnx

    model = build_estimator("fast").eval()
    before = {k: v.clone() for k, v in model.state_dict().items()}
    export_step_onnx(model, tmp_path / "estimator_step.onnx", estimator_metadata("fast", 1, 0.0))
    assert not model.training
    assert all(torch.equal(v, before[k]) for k, v in model.state_dict().items())
