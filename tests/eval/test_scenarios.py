"""Navigation scenarios of reasan-play (scasparse, scadense, maze, dymaze, hold, multirobot) and `paper`, in CPU
MuJoCo with the shipped loco model under tiny random-weight shield / nav / estimator models built here: scene
set-ups, the goal-direction command, a 5 s episode of each scenario, torch vs ONNX pipeline parity, the CLI's
table / JSON / mp4 / PNG, multi-robot metrics, the paper report and the error messages."""

from __future__ import annotations

import json
import math
import shutil
import warnings

import imageio.v2 as imageio
import numpy as np
import onnx
import pytest
import torch
import torch.nn as nn
from PIL import Image

from reasan.cli import play as play_cli
from reasan.policies.export import export_run
from reasan.artifacts import METADATA_KEY
from reasan.errors import ReasanError
from reasan.eval import paper
from reasan.eval import report, systems
from reasan.eval.batched_estimator import BatchedEstimator
from reasan.eval.metrics import episode_metrics
from reasan.eval.scenarios import ScenarioWorlds, run_scenario
from reasan.eval.scene_batch import goal_command, scene_batch
from reasan.eval.systems import ScenarioCfg, make_systems
from reasan.paths import MODELS_DIR

LOCO = MODELS_DIR / "loco"
pytestmark = [pytest.mark.skipif(not (LOCO / "policy.pt").is_file(), reason="needs the shipped loco model"),
              pytest.mark.filterwarnings("ignore::UserWarning")]
class TinyEstimator(nn.Module):
    """The estimator's I/O (grid (1, 15, 30, 180), imu (1, 15, 6) -> rays (1, 180)); depends on the history."""

    def __init__(self):
        super().__init__()
        self.elevation = nn.Parameter(torch.full((30,), 1.0 / 30))
        self.time = nn.Parameter(torch.linspace(0.0, 2.0 / 15, 15))
        self.imu = nn.Linear(6, 180)

    def forward(self, grid, imu):
        g = (grid * self.elevation[None, None, :, None]).sum(2)
        return (g * self.time[None, :, None]).sum(1) + 0.01 * (self.imu(imu) * self.time[None, :, None]).sum(1)


@pytest.fixture(scope="module")
def models(tmp_path_factory, tiny_policy):
    """models/{loco (a copy of the shipped one), shield, nav (exported tiny checkpoints), estimator (ONNX)}."""
    root = tmp_path_factory.mktemp("scenario_models")
    out = root / "models"
    shutil.copytree(LOCO, out / "loco")
    export_run(tiny_policy(root / "runs/shield/model_1.pt", "shield", {"loco_model": str(out / "loco")}, 1),
               out / "shield")
    export_run(tiny_policy(root / "runs/nav/model_1.pt", "nav", {"shield_model": str(out / "shield"),
                                                                     "loco_model": str(out / "loco")}, 2), out / "nav")
    path = out / "estimator" / "estimator.onnx"
    path.parent.mkdir(parents=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(TinyEstimator().eval(), (torch.zeros(1, 15, 30, 180), torch.zeros(1, 15, 6)), str(path),
                          input_names=["grid", "imu"], output_names=["rays"], opset_version=17, dynamo=False)
    proto = onnx.load(str(path))
    entry = proto.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, json.dumps({"family": "estimator", "task": "estimator", "iteration": 0})
    onnx.save(proto, str(path))
    return out


# -- scenes and commands (no physics) ---------------------------------------------------------------------
def test_scene_batches():
    for name in systems.SCENARIOS:
        sb = scene_batch(ScenarioCfg(scenario=name, episodes=3), seed=4)
        again = scene_batch(ScenarioCfg(scenario=name, episodes=3), seed=4)
        assert torch.equal(sb.layout.center_xy_m, again.layout.center_xy_m) and torch.equal(sb.yaw0, again.yaw0)
        n = 6 if name == "multirobot" else 3
        assert sb.num_worlds == n and sb.goal_w.shape == (n, 2)
        static_gap = sb.layout.signed_distance(torch.zeros(n, 1, 2), include_dynamic=False)[:, 0]
        assert (static_gap > 0.3).all(), name  # every robot spawns at its world origin, clear of walls
        if name == "hold":
            assert sb.num_static == 0 and (sb.goal_w == 0).all()
            on = sb.layout.kind[:, sb.num_static:] >= 0
            assert ((on.sum(dim=1) >= 2) & (on.sum(dim=1) <= 4)).all()
            assert (sb.leg_start + sb.leg_target).abs().max() < 1e-5  # every leg runs through the start
        if name in ("scasparse", "scadense"):
            assert (sb.goal_w.norm(dim=1) >= 10.0).all() and sb.num_dynamic == 3
            u = sb.goal_w / sb.goal_w.norm(dim=1, keepdim=True)
            normal = torch.stack([-u[:, 1], u[:, 0]], dim=1)[:, None]
            side = lambda p: (p * normal).sum(-1)  # noqa: E731  offset from the start-goal line
            assert (side(sb.leg_start) * side(sb.leg_target) <= 0).all()  # each obstacle crosses the line
            assert ((sb.leg_target - sb.leg_start).norm(dim=-1) >= 3.0 - 1e-4).all()
        if name == "dymaze":
            along = torch.linspace(0, 1, 20)[:, None]
            legs = sb.leg_start[:, :, None] + (sb.leg_target - sb.leg_start)[:, :, None] * along
            gap = sb.layout.signed_distance(legs.reshape(n, -1, 2), include_dynamic=False).reshape(n, sb.num_dynamic, -1)
            assert (gap.min(dim=-1).values > 0.35).all()  # shuttles stay in the corridors
            assert ((sb.leg_target - sb.leg_start).norm(dim=-1) > 1.0).any()
        if name == "maze":
            assert sb.num_dynamic == 0 and sb.num_static > 128  # more than the MuJoCo pool: re-picked as it walks
        if name == "multirobot":
            assert sb.num_robot_slots == 1 and sb.group.tolist() == [0, 0, 1, 1, 2, 2]
            assert torch.allclose(sb.goal_w[:, 0].abs(), torch.tensor(8.0)) and (sb.goal_w[0, 0] * sb.goal_w[1, 0] < 0)
            # robot 1 starts near robot 0's goal: the two meet head-on
            assert (sb.offset_xy[1] - (sb.offset_xy[0] + sb.goal_w[0])).norm() < 1.0


def test_goal_command():
    cfg = ScenarioCfg()
    cmd = goal_command(torch.tensor([[10.0, 0.0], [0.0, 0.3], [-4.0, 0.0], [3.0, 3.0]]), cfg)
    assert torch.allclose(cmd[0], torch.tensor([1.5, 0.0, 0.0]))
    assert torch.allclose(cmd[1], torch.tensor([0.0, 0.3, 0.0]), atol=1e-6)  # within 0.5 m: no turning
    assert torch.allclose(cmd[2, :2], torch.tensor([-1.0, 0.0]), atol=1e-6) and abs(float(cmd[2, 2])) == 1.5
    assert torch.allclose(cmd[3], torch.tensor([1.5 / math.sqrt(2), 1.0, 1.5 * math.pi / 4]).clamp(max=1.5), atol=1e-5)


def test_batched_estimator_history(tmp_path):
    from reasan.estimator.model import build_estimator

    path = tmp_path / "estimator.pt"
    torch.save({"variant": "gru", "model": build_estimator("gru").state_dict(), "metadata": {}}, path)
    est = BatchedEstimator(tmp_path, num_worlds=2)  # the folder: estimator.pt, torch, batched
    grav, gyro = torch.tensor([[0.0, 0.0, -1.0]] * 2), torch.zeros(2, 3)
    rays = est(torch.full((2, 30, 180), 1.5), grav, gyro)
    assert rays.shape == (2, 180) and torch.isfinite(rays).all()
    grid, imu = torch.from_numpy(est.history.grid), torch.from_numpy(est.history.imu)  # views: follow later pushes
    assert (grid[:, :-1] == 0).all() and torch.allclose(grid[:, -1], torch.tensor(0.5))  # zero-padded, /3
    assert torch.allclose(imu, torch.tensor([0.0, 0.0, -1.0, 0.0, 0.0, 0.0]).expand(2, 15, 6))  # first frame
    est(torch.full((2, 30, 180), 3.0), grav, gyro + 1.0)
    assert torch.allclose(grid[:, -2:, 0, 0], torch.tensor([0.5, 1.0])) and (imu[:, -1, 3:] == 1.0).all()
    empty = tmp_path / "none"
    empty.mkdir()
    with pytest.raises(ReasanError, match="holds no estimator"):
        BatchedEstimator(empty, 1)
    from reasan.estimator.export import estimator_metadata, export_step_onnx

    step = tmp_path / "estimator_step.onnx"
    export_step_onnx(build_estimator("fast"), step, estimator_metadata("fast", 0, None))
    with pytest.raises(ReasanError, match="one-tick graph; the batched evaluation runs the full-history one"):
        BatchedEstimator(step, 1)


# -- episodes -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name,rays", [(n, "gt") for n in systems.SCENARIOS] + [("hold", "estimator")])
def test_five_second_episode_of_each_scenario(models, name, rays):
    cfg = ScenarioCfg(scenario=name, episodes=1, episode_s=5.0, rays=rays)
    result = run_scenario(cfg, make_systems(["reasan"], models, rays=rays))
    stats = result["systems"]["REASAN"]
    parts = sum(stats[k]["mean"] for k in ("success_percent", "termination_percent", "timeout_percent"))
    assert parts == pytest.approx(100.0) and stats["collisions_per_min"]["mean"] >= 0.0
    assert stats["min_clearance_m"]["mean"] > 0.0 and len(stats["success_percent"]["per_seed"]) == 1
    if name == "multirobot":
        assert {"robot_collisions", "reaction_distance_m", "min_robot_distance_m", "traversals_per_min"} <= set(stats)
    trace = result["traces"]["REASAN"].arrays()
    assert trace["rays"].shape[1] == 180 and len(trace["t"]) <= 250 and trace["active"][0]
    text = report.format_results(result)
    assert text.startswith(f"{name}:") and "REASAN" in text and "succ %" in text
    doc = report.jsonable(result)
    assert json.loads(json.dumps(doc))["systems"]["REASAN"].keys() == stats.keys()


def test_torch_and_onnx_pipeline_agree(models):
    """The batched torch stack (policy.pt, BatchedEstimator) builds every observation as the ONNX Pipeline does."""
    traces = []
    for onnx_mode in (False, True):
        cfg = ScenarioCfg(scenario="hold", episodes=2, episode_s=1.0, rays="estimator", onnx=onnx_mode)
        system = make_systems(["reasan"], models, rays="estimator")[0]
        traces.append(ScenarioWorlds(cfg, system, seed=1).run(stop_early=False)["trace"].arrays())
    for key in ("xy", "command", "output", "rays"):
        assert np.abs(traces[0][key] - traces[1][key]).max() < 1e-4, key
    assert np.abs(np.diff(traces[0]["rays"], axis=0)).max() > 0  # the estimator's rays change with the history


def test_multirobot_head_on_collide_without_shield(models):
    cfg = ScenarioCfg(scenario="multirobot", episodes=1, episode_s=4.0, multirobot_length_m=3.0)
    worlds = ScenarioWorlds(cfg, make_systems(["pass-through"], models)[0], seed=0)
    sb = worlds.scene
    slot = sb.num_static + sb.num_dynamic
    assert torch.allclose(worlds.layout.center_xy_m[0, slot], sb.offset_xy[1] - sb.offset_xy[0], atol=0.05)
    r = worlds.run()
    m = episode_metrics(r, worlds.step_dt, multirobot=True)
    assert m["robot_collisions"] >= 1 and m["min_robot_distance_m"] < 1.0
    assert m["reactions"] == 0.0 and math.isnan(m["reaction_distance_m"])  # pass-through never deviates


# -- CLI ------------------------------------------------------------------------------------------------
def test_cli_table_json_video_plot(models, tmp_path, capsys):
    video, plot, out = tmp_path / "run.mp4", tmp_path / "run.png", tmp_path / "run.json"
    play_cli.main(["scasparse", "--models-dir", str(models), "--modules", "reasan,rea,pass-through", "--episodes", "2",
                   "--seeds", "2", "--episode-s", "2", "--video", str(video), "--plot", str(plot), "--out", str(out)])
    printed = capsys.readouterr().out
    assert all(label in printed for label in ("REASAN", "REA ", "pass-through", "succ %", "min clear m"))
    result = json.loads(out.read_text())
    assert list(result["systems"]) == ["REASAN", "REA", "pass-through"] and result["config"]["seeds"] == [0, 1]
    assert len(result["systems"]["REA"]["termination_percent"]["per_seed"]) == 2
    assert video.read_bytes()[4:8] == b"ftyp"
    reader = imageio.get_reader(str(video))
    assert reader.count_frames() == 50  # 2 s at 50 Hz, every 2nd step
    assert reader.get_data(0).shape == (360, 480, 3)
    reader.close()
    assert Image.open(plot).size == (1200, 600)


def test_paper_writes_results_md(models, tmp_path, capsys):
    md, out = tmp_path / "results.md", tmp_path / "paper.json"
    play_cli.main(["paper", "--models-dir", str(models), "--episodes", "1", "--seeds", "1", "--episode-s", "0.5",
                   "--results-md", str(md), "--out", str(out)])
    text = md.read_text()
    assert "| scasparse | REASAN |" in text and "91.1 ± 1.9" in text and "| REASAN | " in text and "65.8 ± 3.4" in text
    assert "| maze | End2End | not run" in text and "REASAN-GRU | not run" in text
    result = json.loads(out.read_text())
    assert set(result["table_i"]) == set(paper.TABLE_I_SCENARIOS) and "REASAN (GT rays)" in result["table_ii"]["hold"]
    assert "Table II / hold" in capsys.readouterr().out


def test_errors(models, tmp_path, capsys, cli_error):
    msg = cli_error(play_cli.main, ["scasprse"])
    assert all(n in msg for n in ("valid scenarios", *systems.SCENARIOS, "paper"))
    partial = tmp_path / "models"
    shutil.copytree(models, partial, ignore=shutil.ignore_patterns("nav", "estimator"))
    msg = cli_error(play_cli.main, ["maze", "--models-dir", str(partial)])
    assert "REASAN needs the nav module" in msg and "reasan-train nav" in msg and "--nav" in msg
    msg = cli_error(play_cli.main, ["hold", "--models-dir", str(partial), "--modules", "rea", "--rays", "estimator"])
    assert "estimator module" in msg and "reasan-train estimator" in msg
    msg = cli_error(play_cli.main, ["scadense", "--models-dir", str(partial), "--modules", "end2end"])
    assert "End2End" in msg and "no model" in msg
    msg = cli_error(play_cli.main, ["scadense", "--models-dir", str(tmp_path / "empty")])
    assert "loco module" in msg and "reasan-train loco" in msg
    assert "valid --modules" in cli_error(play_cli.main, ["hold", "--models-dir", str(models), "--modules", "rea,foo"])
    assert "at least 2 robots" in cli_error(play_cli.main, ["multirobot", "--models-dir", str(models), "--robots", "1"])
    with pytest.raises(ReasanError, match="valid scenarios"):
        systems.check_cfg(ScenarioCfg(scenario="nowhere"))
