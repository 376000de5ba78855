"""The three CLIs: every bad input exits 2 with a one-line 'error: ...' message; the happy paths run."""

from __future__ import annotations

import json
import shutil

import onnx
import pytest
import torch

from reasan.cli import export as export_cli
from reasan.cli import play as play_cli
from reasan.cli import train as train_cli
from reasan.artifacts import METADATA_KEY


@pytest.fixture(autouse=True)
def in_tmp(tmp_path, monkeypatch):
    """Run every CLI from a scratch folder, so a default runs/ folder could never land in the repo."""
    monkeypatch.chdir(tmp_path)


def test_train_unknown_task(capsys, cli_error):
    msg = cli_error(train_cli.main, ["walk"])
    assert "unknown task 'walk'" in msg and "valid tasks: loco, loco-stage2, loco-rough, shield" in msg


def test_train_nav_without_a_shield_names_the_missing_model(capsys, cli_error):
    msg = cli_error(train_cli.main, ["nav", "--shield", "no_such_shield"])
    assert "no_such_shield" in msg and "reasan-train shield" in msg


def test_train_unknown_set_key_names_closest(capsys, cli_error):
    msg = cli_error(train_cli.main, ["loco", "--set", "env.rewards.trak_lin_vel_xy_exp=1.0"])
    assert "unknown config key 'env.rewards.trak_lin_vel_xy_exp'" in msg
    assert "env.rewards.track_lin_vel_xy_exp" in msg


def test_train_malformed_set_item(capsys, cli_error):
    msg = cli_error(train_cli.main, ["loco", "--set", "env.rewards.alive"])
    assert "expected key=value" in msg


def test_train_bad_set_value(capsys, cli_error):
    msg = cli_error(train_cli.main, ["loco", "--set", "env.num_envs=many"])
    assert "env.num_envs" in msg and "cannot parse" in msg


def test_train_resume_missing_path(tmp_path, capsys, cli_error):
    msg = cli_error(train_cli.main, ["loco", "--resume", str(tmp_path / "no_such_run")])
    assert "does not exist" in msg and "no_such_run" in msg


def test_train_resume_empty_folder(tmp_path, capsys, cli_error):
    (tmp_path / "empty").mkdir()
    msg = cli_error(train_cli.main, ["loco", "--resume", str(tmp_path / "empty")])
    assert "no model_<iteration>.pt" in msg


def test_train_resume_obs_size_mismatch(checkpoint_path, tmp_path, capsys, cli_error):
    ckpt = torch.load(checkpoint_path, weights_only=False)
    ckpt["infos"]["obs_dims"] = {"actor": 48, "critic": 91}
    bad = tmp_path / "model_2.pt"
    torch.save(ckpt, bad)
    msg = cli_error(train_cli.main, ["loco", "--resume", str(bad), "--num-envs", "4", "--device", "cpu",
                                      "--run-dir", str(tmp_path / "out")])
    assert "obs sizes" in msg and "48" in msg and "45" in msg
    assert not list((tmp_path / "out").glob("model_*.pt"))


def test_train_resume_non_reasan_pt(tmp_path, capsys, cli_error):
    foreign = tmp_path / "foreign.pt"
    torch.save({"model": {"w": torch.zeros(3)}}, foreign)
    msg = cli_error(train_cli.main, ["loco", "--resume", str(foreign)])
    assert "not a reasan-train checkpoint" in msg


def test_train_resume_corrupt_file(tmp_path, capsys, cli_error):
    corrupt = tmp_path / "model_5.pt"
    corrupt.write_bytes(b"\x00garbage")
    msg = cli_error(train_cli.main, ["loco", "--resume", str(tmp_path)])
    assert "cannot read checkpoint" in msg


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
def test_train_cuda_without_gpu(capsys, cli_error):
    msg = cli_error(train_cli.main, ["loco", "--device", "cuda"])
    assert "no CUDA device" in msg


def test_train_list_keys(capsys):
    train_cli.main(["loco", "--list-keys"])
    out = capsys.readouterr().out
    assert "env.rewards.track_lin_vel_xy_exp = 2.0" in out
    assert "agent.ppo.learning_rate = 0.001" in out


def test_play_unknown_scenario_lists_valid(capsys, cli_error):
    msg = cli_error(play_cli.main, ["stairs"])
    assert "unknown scenario 'stairs'" in msg and "valid scenarios: walk" in msg


def test_play_missing_policy_file(tmp_path, capsys, cli_error):
    msg = cli_error(play_cli.main, ["walk", "--policy", str(tmp_path / "nope.onnx")])
    assert "not found" in msg and "nope.onnx" in msg
    msg = cli_error(play_cli.main, ["walk", "--policy", str(tmp_path / "nope_run")])
    assert "not found" in msg


@pytest.mark.skipif(play_cli.MODELS_DIR.joinpath("loco", "policy.onnx").is_file(), reason="a shipped model exists")
def test_play_without_shipped_model(capsys, cli_error):
    msg = cli_error(play_cli.main, ["walk"])
    assert "no shipped loco model" in msg and "--policy" in msg


def test_play_policy_of_wrong_family(exported, tmp_path, capsys, cli_error):
    model = onnx.load(str(exported / "policy.onnx"))
    for prop in model.metadata_props:
        if prop.key == METADATA_KEY:
            meta = json.loads(prop.value)
            meta["family"] = "nav"
            prop.value = json.dumps(meta)
    onnx.save(model, str(tmp_path / "nav.onnx"))
    msg = cli_error(play_cli.main, ["walk", "--policy", str(tmp_path / "nav.onnx")])
    assert "walk needs a locomotion policy" in msg and "'nav'" in msg


def test_export_empty_dir(tmp_path, capsys, cli_error):
    (tmp_path / "empty").mkdir()
    msg = cli_error(export_cli.main, [str(tmp_path / "empty"), "--out", str(tmp_path / "out")])
    assert "no model_<iteration>.pt" in msg
    assert not (tmp_path / "out").exists()


def test_export_missing_dir(tmp_path, capsys, cli_error):
    msg = cli_error(export_cli.main, [str(tmp_path / "missing"), "--out", str(tmp_path / "out")])
    assert "does not exist" in msg


def test_export_non_reasan_checkpoint(tmp_path, capsys, cli_error):
    torch.save({"weights": torch.zeros(1)}, tmp_path / "model_3.pt")
    msg = cli_error(export_cli.main, [str(tmp_path), "--out", str(tmp_path / "out")])
    assert "not a reasan-train checkpoint" in msg


def test_export_cli_prints_summary(checkpoint_path, tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(checkpoint_path, run / checkpoint_path.name)
    export_cli.main([str(run), "--out", str(tmp_path / "out")])
    out = capsys.readouterr().out
    assert "(iteration 2)" in out and "ONNX vs torch max abs error" in out
    assert (tmp_path / "out" / "policy.onnx").is_file()


def test_play_walk_tour_cli(exported, tmp_path, capsys):
    out_json = tmp_path / "walk.json"
    play_cli.main(["walk", "--policy", str(exported / "policy.onnx"), "--out", str(out_json)])
    printed = capsys.readouterr().out
    assert "falls:" in printed and "forward 0.5" in printed
    result = json.loads(out_json.read_text())
    from reasan.eval.walk import WALK_TOUR

    assert [s["name"] for s in result["segments"]] == [s.name for s in WALK_TOUR]
    assert isinstance(result["falls"], int) and result["falls"] >= 0


def test_train_killed_with_sigterm_saves_and_resumes(tmp_path):
    """A job killed mid-run (SIGTERM, as batch schedulers do) leaves its last iteration on disk."""
    import signal
    import subprocess
    import sys

    run = tmp_path / "killed"
    cmd = [sys.executable, "-m", "reasan.cli.train", "loco", "--num-envs", "4", "--max-iterations", "10000",
           "--run-dir", str(run), "--set", "agent.num_steps_per_env=4"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    for line in proc.stdout:  # wait for two completed iterations
        if line.startswith("it 2/"):
            break
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 130, out
    saved = sorted(run.glob("model_*.pt"))
    assert saved and not list(run.glob("*.tmp"))
    assert torch.load(saved[-1], weights_only=False)["iter"] >= 1
    train_cli.main(["loco", "--resume", str(run), "--max-iterations", "1", "--num-envs", "4"])
    assert max(int(p.stem.split("_")[1]) for p in run.glob("model_*.pt")) > int(saved[-1].stem.split("_")[1])


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_train_warp_backend_without_cuda(capsys, cli_error):
    msg = cli_error(train_cli.main, ["loco", "--backend", "warp", "--num-envs", "2"])
    assert "no CUDA device" in msg and "--backend cpu" in msg


def test_checkpoint_moves_between_backends(checkpoint_path, tmp_path):
    """A cpu-backend checkpoint resumes on the warp backend (warp's CPU device here): models are shared."""
    pytest.importorskip("mujoco_warp")
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(checkpoint_path, run / checkpoint_path.name)
    start = torch.load(checkpoint_path, weights_only=False)["iter"]
    train_cli.main(["loco", "--resume", str(run), "--backend", "warp", "--set", "env.sim_device=cpu",
                    "--num-envs", "4", "--max-iterations", "1", "--set", "agent.num_steps_per_env=4"])
    assert (run / f"model_{start + 1}.pt").is_file()


def test_train_more_mini_batches_than_envs(capsys, cli_error):
    msg = cli_error(train_cli.main, ["loco", "--num-envs", "2", "--set", "agent.ppo.num_mini_batches=4"])
    assert "num_mini_batches=4" in msg and "--num-envs" in msg


def test_ctrl_c_in_play_is_one_line_and_exit_130(tmp_path):
    """Ctrl-C printed a traceback in reasan-play, reasan-export and reasan-bench (train already handled it)."""
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "reasan.cli.play", "herding", "--episodes", "2", "--out", "r.json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for line in proc.stdout:  # in the middle of the work
        if line.startswith("running"):
            break
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and err.strip() == "interrupted", err
    assert not (tmp_path / "r.json").exists()


def test_every_cli_turns_an_interrupt_into_one_line(capsys):
    from reasan.cli import bench as bench_cli
    from reasan.cli import user_errors

    for main in (play_cli.main, export_cli.main, bench_cli.main, train_cli.main):
        assert main.__wrapped__ is not None  # each entry point goes through user_errors

    @user_errors
    def interrupted(argv=None):
        raise KeyboardInterrupt("'exported/loco' left as it was")

    with pytest.raises(SystemExit) as exc:
        interrupted([])
    assert exc.value.code == 130
    assert capsys.readouterr().err == "interrupted; 'exported/loco' left as it was\n"
