"""torchrun with 2 CPU processes (gloo): gradients are all-reduced, so both ranks end with identical weights."""

import os
import re
import subprocess
import sys

import torch


def test_two_ranks_train_in_sync(tmp_path):
    run = tmp_path / "dist"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
           "-m", "reasan.cli.train", "loco", "--device", "cpu", "--num-envs", "4", "--max-iterations", "2",
           "--run-dir", str(run), "--set", "env.num_threads=1", "--set", "agent.num_steps_per_env=8"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tmp_path,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert proc.returncode == 0, proc.stdout + proc.stderr
    match = re.search(r"weights of 2 ranks: max abs difference (\S+)", proc.stdout)
    assert match, proc.stdout
    assert float(match.group(1)) == 0.0
    assert len(list(run.glob("events.out.tfevents.*"))) == 1, "only rank 0 logs"
    ckpt = torch.load(run / "model_1.pt", weights_only=False)
    assert ckpt["infos"]["total_env_steps"] == 2 * 8 * 4 * 2, "env-steps count both ranks"
