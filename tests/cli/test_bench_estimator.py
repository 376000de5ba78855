"""reasan-bench estimator: exported models on the same validation frames give the loss torch computes, the
ratios to the first model, evenly spaced frame subsets and one-line errors before any work."""

import json

import numpy as np
import pytest
import torch

from reasan.cli.bench import main as bench_main
from reasan.errors import ReasanError
from reasan.estimator.dataset import ShardDataset, ShardWriter
from reasan.estimator.export import estimator_metadata, export_onnx, export_step_onnx
from reasan.estimator.loss import conservative_loss
from reasan.estimator.model import build_estimator
from reasan.cli.bench_estimator import bench_estimator, evaluation_frames


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    """A collection with a 40-frame val/ split and two exported random-weight estimators (fast, main)."""
    root = tmp_path_factory.mktemp("bench-estimator")
    rng = np.random.default_rng(0)
    with ShardWriter(root / "data" / "val", frames_per_shard=16) as writer:
        for t in range(10):
            grid = rng.uniform(0.3, 3.0, (4, 30, 180))
            imu = np.concatenate([np.tile([0.0, 0.0, -1.0], (4, 1)), rng.normal(0, 0.3, (4, 3))], axis=1)
            writer.add(grid, imu, grid.min(axis=1) / 3.0, np.full(4, t == 4))
    models = {}
    for seed, variant in enumerate(("fast", "main")):
        torch.manual_seed(seed)
        models[variant] = build_estimator(variant).eval()
        (root / variant).mkdir()
        export_onnx(models[variant], root / variant / "estimator.onnx", estimator_metadata(variant, 1, 0.0))
    export_step_onnx(models["fast"], root / "fast" / "estimator_step.onnx", estimator_metadata("fast", 1, 0.0))
    return root, models


def test_rows_match_torch_on_the_same_frames(setup):
    root, models = setup
    r = bench_estimator([root / "fast", root / "main" / "estimator.onnx"], root / "data", limit=12)
    assert r["frames"] == 12 and r["data"].endswith("val")
    data = ShardDataset(root / "data" / "val")
    frames = evaluation_frames(len(data), 12)
    grid, imu, rays = (torch.stack(x) for x in zip(*(data[int(i)] for i in frames)))
    for row, variant in zip(r["models"], ("fast", "main")):
        assert row["variant"] == variant and row["frames"] == 12
        with torch.inference_mode():
            pred = models[variant](grid, imu)
        assert row["conservative_loss"] == pytest.approx(float(conservative_loss(pred, rays)), rel=1e-4)
        assert row["mae_m"] == pytest.approx(float((pred - rays).abs().mean()) * 3.0, rel=1e-4)
        assert 0.0 < row["median_ms"] <= row["p99_ms"]
    first, second = r["models"]
    assert 0.0 < first["step_median_ms"] <= first["step_p99_ms"]  # fast has the one-tick graph, main not
    assert second["step_median_ms"] is None
    assert first["loss_vs_first"] == 1.0
    assert second["loss_vs_first"] == pytest.approx(second["conservative_loss"] / first["conservative_loss"])


def test_evaluation_frames_are_all_or_evenly_spaced():
    assert evaluation_frames(5, None).tolist() == [0, 1, 2, 3, 4]
    assert evaluation_frames(5, 9).tolist() == [0, 1, 2, 3, 4]
    assert evaluation_frames(101, 5).tolist() == [0, 25, 50, 75, 100]


def test_cli_writes_json_and_rejects_bad_input_in_one_line(setup, tmp_path, capsys):
    root, _ = setup
    out = tmp_path / "est.json"
    bench_main(["estimator", "--data", str(root / "data"), "--models", str(root / "fast"), "--frames", "4",
                "--out", str(out)])
    assert "cons. loss" in capsys.readouterr().out
    assert json.loads(out.read_text())["models"][0]["frames"] == 4
    with pytest.raises(SystemExit):
        bench_main(["estimator", "--models", str(root / "fast")])
    assert "needs --data" in capsys.readouterr().err
    with pytest.raises(ReasanError, match="is a 'loco' model; reasan-bench estimator needs a 'estimator' model"):
        (root / "policy").mkdir()
        export_onnx(build_estimator("fast"), root / "policy" / "estimator.onnx", {"family": "loco"})
        bench_estimator([root / "policy"], root / "data")
    with pytest.raises(ReasanError, match="is not a folder"):
        bench_estimator([root / "fast"], root / "missing")
    with pytest.raises(ReasanError, match="is not a full-history estimator graph"):
        bench_estimator([root / "fast" / "estimator_step.onnx"], root / "data")
