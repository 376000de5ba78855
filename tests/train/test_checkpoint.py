"""Checkpoints: an interrupt during the save waits for the rename; the run's files are listed in order."""

import os
import signal
import subprocess
import sys
import textwrap

import pytest
import torch

from reasan.artifacts import policy_checkpoints
from reasan.train.checkpoint import deferred_interrupts, save_atomic


def test_sigint_inside_the_block_arrives_after_it():
    done = []
    with pytest.raises(KeyboardInterrupt):
        with deferred_interrupts():
            os.kill(os.getpid(), signal.SIGINT)
            done.append("finished")  # still runs: the interrupt waits
    assert done == ["finished"]


def test_sigterm_during_save_keeps_the_file(tmp_path):
    """A process killed (SIGTERM, default action) while saving still leaves the complete checkpoint."""
    script = textwrap.dedent(f"""
        import os, signal, torch
        from reasan.train import checkpoint
        real_save = torch.save
        def slow_save(obj, f):
            os.kill(os.getpid(), signal.SIGTERM)  # arrives in the middle of the save
            real_save(obj, f)
        torch.save = slow_save
        checkpoint.save_atomic({{"w": torch.arange(5)}}, __import__("pathlib").Path({str(tmp_path / "model_3.pt")!r}))
        print("not reached")
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == -signal.SIGTERM, proc.stderr
    assert "not reached" not in proc.stdout
    assert torch.equal(torch.load(tmp_path / "model_3.pt")["w"], torch.arange(5))
    assert not list(tmp_path.glob("*.tmp"))


def test_policy_checkpoints_sort_by_iteration(tmp_path):
    for it in (10, 2, 100):
        save_atomic({"it": it}, tmp_path / f"model_{it}.pt")
    (tmp_path / "model_x.pt").write_bytes(b"")
    assert [p.name for p in policy_checkpoints(tmp_path)] == ["model_2.pt", "model_10.pt", "model_100.pt"]


def test_nested_deferral_delivers_once_after_the_outer_block():
    done = []
    with pytest.raises(KeyboardInterrupt):
        with deferred_interrupts():
            with deferred_interrupts():
                os.kill(os.getpid(), signal.SIGINT)
            done.append("outer still runs")
    assert done == ["outer still runs"]
