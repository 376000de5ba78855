"""Training on a tiny synthetic shard set (rays = nearest grid range per azimuth): the validation loss
falls, checkpoints resume at the next epoch, a run exports, mismatched checkpoints are refused."""

import numpy as np
import pytest
import torch

from reasan.errors import ReasanError
from reasan.cli.estimator import train_main
from reasan.estimator.dataset import ShardDataset, ShardWriter
from reasan.estimator.loss import huber_loss
from reasan.estimator.model import build_estimator
from reasan.estimator.trainer import (EstimatorTrainCfg, EstimatorTrainer, load_estimator_checkpoint, load_initial_weights,
                                      load_weights, recalibrate_batchnorm)
from reasan.train.checkpoint import save_atomic


def write_split(out, steps, seed, worlds=4):
    rng = np.random.default_rng(seed)
    with ShardWriter(out, frames_per_shard=64) as writer:
        for t in range(steps):
            grid = rng.uniform(0.3, 3.0, (worlds, 30, 180))
            rays = grid.min(axis=1) / 3.0
            imu = np.concatenate([np.tile([0.0, 0.0, -1.0], (worlds, 1)), rng.normal(0, 0.3, (worlds, 3))], axis=1)
            writer.add(grid, imu, rays, np.full(worlds, t % 25 == 0))


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("estimator-data")
    write_split(root / "train", 50, seed=0)  # 200 frames
    write_split(root / "val", 12, seed=1)  # 48 frames
    return root


def args(data, run, *extra):
    return ["--data", str(data), "--run-dir", str(run), "--device", "cpu", "--batch-frames", "32", "--lr", "1e-3", *extra]


def test_train_resume_and_export(data, tmp_path, capsys):
    run = tmp_path / "run"
    first = train_main(args(data, run, "--variant", "gru", "--epochs", "2"))
    records = first["records"]
    assert [r["epoch"] for r in records] == [1, 2]
    assert records[1]["val_loss"] < records[0]["val_loss"]
    assert {"best.pt", "last.pt"} <= {p.name for p in run.iterdir()}
    assert list(run.glob("events.out.tfevents.*"))
    out = capsys.readouterr().out
    assert "epoch 2/2 | train" in out and "MAE" in out and "ETA" in out

    second = train_main(args(data, run, "--resume", str(run), "--epochs", "3", "--export", str(tmp_path / "export")))
    assert "at epoch 2" in capsys.readouterr().out
    assert [r["epoch"] for r in second["records"]] == [3]
    # the schedule stretches to 3 epochs: epoch 3 runs at cos-annealed 1e-3 (2/3 of the way), not the old end's 0
    assert second["records"][0]["lr"] == pytest.approx(1e-3 * 0.25)
    assert second["export"]["variant"] == "gru" and (tmp_path / "export" / "estimator.onnx").is_file()
    assert second["export"]["epochs"] >= 1

    # a new run from the exported weights: their variant and values, a fresh schedule
    exported = torch.load(tmp_path / "export" / "estimator.pt", weights_only=True)
    fresh = EstimatorTrainer(EstimatorTrainCfg(variant="gru", device="cpu"), [], [], tmp_path / "unused")
    load_weights(fresh.model, load_initial_weights(tmp_path / "export"), "gru")
    assert all(torch.equal(fresh.model.state_dict()[k], v) for k, v in exported["model"].items())
    third = train_main(args(data, tmp_path / "init", "--init", str(tmp_path / "export"), "--epochs", "1"))
    assert "starting from the weights of" in capsys.readouterr().out
    assert third["records"][0]["lr"] == pytest.approx(1e-3)
    assert load_estimator_checkpoint(tmp_path / "init")["variant"] == "gru"
    with pytest.raises(ReasanError, match="pass one of them"):
        train_main(args(data, tmp_path / "init", "--init", str(tmp_path / "export"), "--resume", str(run)))


def test_resume_with_another_variant_is_a_one_line_error(data, tmp_path):
    run = tmp_path / "run"
    train_main(args(data, run, "--variant", "gru", "--epochs", "1"))
    with pytest.raises(ReasanError, match="is of estimator variant 'gru', not 'convgru'; pass --variant gru") as err:
        train_main(args(data, run, "--resume", str(run), "--variant", "convgru", "--epochs", "2"))
    assert "\n" not in str(err.value)

    ckpt = torch.load(run / "last.pt", weights_only=True)
    ckpt["model"]["out.2.weight"] = torch.zeros(90, 512)
    save_atomic(ckpt, tmp_path / "other.pt")
    cfg = EstimatorTrainCfg(variant="gru", device="cpu")
    with pytest.raises(ReasanError, match=r"does not fit the 'gru' estimator: 1 tensors .*'out\.2\.weight'"):
        EstimatorTrainer(cfg, [], [], tmp_path / "new", resume=tmp_path / "other.pt")
    with pytest.raises(ReasanError, match="not an estimator checkpoint"):
        save_atomic({"model": {}}, tmp_path / "foreign.pt")
        EstimatorTrainer(cfg, [], [], tmp_path / "new", resume=tmp_path / "foreign.pt")


def test_a_run_stopped_inside_an_epoch_resumes_at_its_next_batch(data, tmp_path, capsys):
    """The budget stops the run after one batch; the resumed run ends with the weights of one never stopped."""
    cfg = EstimatorTrainCfg(variant="gru", epochs=1, batch_frames=16, lr=1e-3, device="cpu")
    train, val = ShardDataset(data / "train"), ShardDataset(data / "val")
    stopped = EstimatorTrainer(cfg, train, val, tmp_path / "stopped")
    assert stopped.train(max_minutes=1e-6) == [] and stopped.epoch == 0 and stopped.epoch_batches == 1
    assert "reached in epoch 1 at batch 1" in capsys.readouterr().out
    resumed = EstimatorTrainer(cfg, train, val, tmp_path / "stopped", resume=tmp_path / "stopped")
    assert "at epoch 0, batch 1" in capsys.readouterr().out
    (record,) = resumed.train(verbose=False)
    whole = EstimatorTrainer(cfg, train, val, tmp_path / "whole")
    (reference,) = whole.train(verbose=False)
    assert record["train_loss"] == pytest.approx(reference["train_loss"], rel=1e-6)
    for name, weight in whole.model.state_dict().items():
        assert torch.equal(resumed.model.state_dict()[name], weight), name


def test_export_without_a_finished_epoch_says_so(data, tmp_path, capsys):
    run = tmp_path / "run"
    result = train_main(args(data, run, "--variant", "gru", "--epochs", "1", "--minutes", "1e-7",
                             "--export", str(tmp_path / "export")))
    assert result["records"] == [] and result["export"] is None and not (tmp_path / "export").exists()
    assert "no epoch has finished" in capsys.readouterr().out


def test_agg_trains_the_main_network_with_huber_and_validates_conservatively(data, tmp_path):
    val = ShardDataset(data / "val")
    small = torch.utils.data.Subset(val, range(16))
    trainer = EstimatorTrainer(EstimatorTrainCfg(variant="agg", epochs=1, batch_frames=16, device="cpu"),
                               small, small, tmp_path / "run")
    assert trainer.loss_fn is huber_loss
    (record,) = trainer.train(verbose=False)
    assert np.isfinite(record["val_loss"]) and record["val_mae_m"] > 0


def test_batchnorm_recalibration_gives_the_statistics_inference_sees():
    """Garbage running statistics are replaced by those of the given data with dropout off: eval-mode output
    then equals the output with batch statistics and no dropout on that same batch."""
    torch.manual_seed(0)
    model = build_estimator("fast")
    grid, imu = torch.rand(32, 15, 30, 180), torch.randn(32, 15, 6)
    norms = [m for m in model.modules() if isinstance(m, torch.nn.BatchNorm1d)]
    for m in norms:
        m.running_mean.fill_(5.0)
        m.running_var.fill_(1e-3)
    with torch.no_grad():
        model.eval()
        stale = model(grid, imu)
        for m in norms:
            m.train()
        expected = model(grid, imu)  # batch statistics, dropout off
    assert recalibrate_batchnorm(model, [(grid, imu)], "cpu") == 1
    assert not model.training and all(m.momentum == 0.1 for m in norms)
    with torch.no_grad():
        got = model(grid, imu)
        first_input = model.frames.lidar[1](model.frames.lidar[0](grid.reshape(-1, 30, 180)))
    torch.testing.assert_close(model.frames.lidar[2].running_mean, first_input.mean(dim=(0, 2)))
    # the rest of the gap is running_var's unbiased estimate over few positions in the deepest U-Net level (7 per row)
    assert (got - expected).abs().max() < 0.05 and (stale - expected).abs().max() > 0.5
    before = [m.running_mean.clone() for m in norms]
    assert recalibrate_batchnorm(model, [], "cpu") == 0  # no data: statistics kept, not reset
    assert all(torch.equal(b, m.running_mean) for b, m in zip(before, norms))
