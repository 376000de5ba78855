"""The robot-side runtime needs only numpy, onnxruntime and reasan's contract: it runs (and its benchmark
runs) in a process where torch, the simulators, rsl-rl and the training side cannot be imported."""

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

MODELS = Path(__file__).resolve().parents[2] / "models"
BLOCKED = ("torch", "mujoco", "mujoco_warp", "warp", "rsl_rl", "tensordict", "onnx", "reasan.tasks", "reasan.sim",
           "reasan.train", "reasan.policies", "reasan.eval", "reasan.estimator", "reasan.raycast", "reasan.scene")

GUARD = textwrap.dedent(f"""
    import importlib.abc, sys
    BLOCKED = {BLOCKED!r}
    class Block(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if any(name == b or name.startswith(b + ".") for b in BLOCKED):
                raise ImportError(f"blocked for the runtime test: {{name}}")
            return None
    sys.meta_path.insert(0, Block())
""")


def run_isolated(body: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", GUARD + textwrap.dedent(body)], capture_output=True, text=True,
                          timeout=600, cwd=MODELS.parent)


def test_the_guard_blocks_torch():
    proc = run_isolated("import torch")
    assert proc.returncode != 0 and "blocked for the runtime test: torch" in proc.stderr


@pytest.mark.skipif(not (MODELS / "estimator" / "estimator.onnx").is_file(), reason="needs the shipped models")
def test_pipeline_runs_without_torch_or_simulators():
    proc = run_isolated(f"""
        import json, numpy as np
        from reasan.deploy.pipeline import Pipeline, Sensors
        pipe = Pipeline.from_models_dir({str(MODELS)!r}, rays="estimator")
        rng = np.random.default_rng(0)
        for _ in range(3):
            out = pipe.tick(Sensors(gyro=rng.normal(0, 0.1, 3), gravity=np.array([0.0, 0.0, -1.0]),
                                    joint_pos=rng.normal(0, 0.1, 12), joint_vel=rng.normal(0, 1, 12),
                                    lidar_grid=rng.uniform(0, 3, (30, 180)), goal=np.array([3.0, 1.0])))
        print(json.dumps({{"joint_targets": np.asarray(out.joint_targets).tolist(),
                          "modules": sorted(out.timings_ms), "torch": "torch" in __import__("sys").modules}}))
    """)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert len(result["joint_targets"]) == 12 and result["torch"] is False
    assert result["modules"] == ["estimator", "loco", "nav", "shield"]


@pytest.mark.skipif(not (MODELS / "loco" / "policy.onnx").is_file(), reason="needs the shipped models")
def test_pipeline_benchmark_runs_without_torch(tmp_path):
    out = tmp_path / "bench.json"
    proc = run_isolated(f"""
        from reasan.cli.bench import main
        main(["pipeline", "--models-dir", {str(MODELS)!r}, "--ticks", "5", "--warmup", "1", "--out", {str(out)!r}])
    """)
    assert proc.returncode == 0, proc.stderr
    figures = json.loads(out.read_text())
    assert set(figures["modules"]) == {"estimator", "nav", "shield", "loco"}
    assert all(m["median_ms"] > 0 for m in figures["modules"].values())
