"""reasan-export builds the folder beside the target and swaps it in whole: no mixed or lost models."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap

import pytest

from reasan.cli import export as export_cli
from reasan.policies.export import export_run
from reasan.deploy.model_folder import staging_folder
from reasan.errors import ReasanError


def test_reexport_replaces_the_files_and_reports_the_stale_ones(checkpoint_path, tmp_path, capsys):
    out = tmp_path / "loco"
    export_run(checkpoint_path, out)
    (out / "card.json").write_text("{}")
    export_cli.main([str(checkpoint_path), "--out", str(out)])
    printed = capsys.readouterr().out
    assert "replaced in" in printed and "policy.onnx" in printed
    assert "removed from" in printed and "card.json" in printed
    assert sorted(p.name for p in out.iterdir()) == ["export.json", "policy.onnx", "policy.pt", "policy_int8.onnx"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")], "no staging folder may stay behind"
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o777 & ~umask  # an ordinary folder, not mkdtemp's owner-only one


def test_a_model_of_another_task_needs_force(checkpoint_path, tmp_path):
    out = tmp_path / "shield"
    out.mkdir()
    (out / "export.json").write_text(json.dumps({"family": "shield", "task": "shield"}))
    (out / "card.json").write_text("{}")
    with pytest.raises(ReasanError, match="holds a shield model .* pass --force"):
        export_run(checkpoint_path, out)
    assert sorted(p.name for p in out.iterdir()) == ["card.json", "export.json"]
    export_run(checkpoint_path, out, force=True)
    assert json.loads((out / "export.json").read_text())["family"] == "loco"


def test_out_that_is_a_file_is_refused(checkpoint_path, tmp_path):
    target = tmp_path / "policy.onnx"
    target.write_text("not a folder")
    with pytest.raises(ReasanError, match="is a file; give a folder"):
        export_run(checkpoint_path, target)
    assert target.read_text() == "not a folder"


def test_kill_during_export_leaves_the_old_model_whole(checkpoint_path, tmp_path):
    out = tmp_path / "loco"
    export_run(checkpoint_path, out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    script = textwrap.dedent(f"""
        import os, signal, torch
        from reasan.policies import export
        real = export.rollout_parity
        def parity_then_die(*args, **kwargs):
            real(*args, **kwargs)
            os.kill(os.getpid(), signal.SIGKILL)  # after the new ONNX is written, before anything is swapped
        export.rollout_parity = parity_then_die
        export.export_run({str(checkpoint_path)!r}, {str(out)!r})
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert proc.returncode == -signal.SIGKILL
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert list(tmp_path.glob(".loco.new-*")), "the killed export left its staging folder"
    export_run(checkpoint_path, out)  # the next export clears it
    assert not list(tmp_path.glob(".loco.new-*"))


def test_a_swap_killed_between_its_renames_is_undone_by_the_next_export(tmp_path):
    out = tmp_path / "loco"
    old = tmp_path / ".loco.old"
    old.mkdir()
    (old / "policy.onnx").write_text("old model")
    staged = staging_folder(out)  # finds the interrupted swap and puts the old folder back
    assert (out / "policy.onnx").read_text() == "old model" and not old.exists()
    staged.rmdir()
