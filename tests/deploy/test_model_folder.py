"""reasan-export builds the folder beside the target and swaps it in whole: no mixed or lost models, and it
never removes what no export wrote."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap

import pytest

from reasan.cli import export as export_cli
from reasan.policies.export import export_run
from reasan.deploy.model_folder import staging_folder
from reasan.errors import ReasanError


def tree(root) -> dict[str, str]:
    """Every file and folder under ``root`` with its sha256 (folders: 'dir')."""
    return {str(p.relative_to(root)): "dir" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*"))}


def test_reexport_replaces_the_files_and_removes_only_the_earlier_exports(checkpoint_path, tmp_path, capsys):
    out = tmp_path / "loco"
    export_run(checkpoint_path, out)
    summary = json.loads((out / "export.json").read_text())
    assert summary["files"] == ["export.json", "policy.onnx", "policy.pt", "policy_int8.onnx"]
    summary["files"].append("policy_old.onnx")  # as if an earlier version of the export had written it
    (out / "export.json").write_text(json.dumps(summary))
    (out / "policy_old.onnx").write_text("old graph")
    export_cli.main([str(checkpoint_path), "--out", str(out)])
    printed = capsys.readouterr().out
    assert "replaced in" in printed and "policy.onnx" in printed
    assert "removed from" in printed and "policy_old.onnx" in printed
    assert sorted(p.name for p in out.iterdir()) == ["export.json", "policy.onnx", "policy.pt", "policy_int8.onnx"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")], "no staging folder may stay behind"
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o777 & ~umask  # an ordinary folder, not mkdtemp's owner-only one


def test_an_export_without_a_file_list_owns_the_files_exports_write(checkpoint_path, tmp_path):
    out = tmp_path / "loco"
    out.mkdir()
    (out / "export.json").write_text(json.dumps({"family": "loco", "task": "loco"}))  # older exports list no files
    (out / "policy.onnx").write_text("old graph")
    export_run(checkpoint_path, out)
    assert (out / "policy.onnx").read_bytes() != b"old graph"


@pytest.mark.parametrize("force", [False, True])
@pytest.mark.parametrize("layout", ["runs", "project", "notes"])
def test_export_never_removes_what_no_export_wrote(layout, force, trained_run, tmp_path, monkeypatch, capsys,
                                                   cli_error):
    """`--out runs` deleted every run (the exported one too), `--out proj` a project's README.md, src/ and runs/,
    a loco export a note beside it; now each is refused in one line, forced or not, and nothing changes."""
    monkeypatch.chdir(tmp_path)
    target = tmp_path / "work"
    runs = target / "runs" if layout == "project" else target
    shutil.copytree(trained_run, runs / "loco")
    (runs / "nav-old").mkdir()
    (runs / "nav-old" / "model_7.pt").write_bytes(b"another run")
    run, out = runs / "loco", target
    if layout == "project":
        (target / "README.md").write_text("# my project\n")
        (target / "src").mkdir()
        (target / "src" / "main.py").write_text("print('hi')\n")
    if layout == "notes":  # an earlier export beside a user's note; the run lives elsewhere
        shutil.rmtree(runs)
        target.mkdir()
        run = trained_run
        export_run(run, target)
        (target / "my_notes.txt").write_text("tuned the gains\n")
    before = tree(tmp_path)
    msg = cli_error(export_cli.main, [str(run), "--out", str(out), *(["--force"] if force else [])])
    assert "holds" in msg and "--out" in msg
    if layout == "notes":
        assert "my_notes.txt" in msg and "even with --force" in msg
    assert tree(tmp_path) == before


def test_out_that_holds_the_run_is_refused_even_when_empty_of_other_files(checkpoint_path, tmp_path, cli_error):
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(checkpoint_path, run / checkpoint_path.name)
    before = tree(tmp_path)
    msg = cli_error(export_cli.main, [str(run / checkpoint_path.name), "--out", str(run), "--force"])
    assert "holds the run being exported" in msg
    assert tree(tmp_path) == before


@pytest.mark.parametrize("out", [".", "..", "sub/.."])
def test_out_that_is_the_working_folder_is_refused(out, checkpoint_path, tmp_path, monkeypatch, cli_error):
    """`--out .` gave an OSError traceback."""
    work = tmp_path / "work"
    (work / "sub").mkdir(parents=True)
    monkeypatch.chdir(work)
    before = tree(tmp_path)
    assert "is the working folder or holds it" in cli_error(export_cli.main, [str(checkpoint_path), "--out", out])
    assert tree(tmp_path) == before


def test_out_makes_at_most_one_missing_folder_and_says_so(checkpoint_path, tmp_path, capsys, cli_error):
    msg = cli_error(export_cli.main, [str(checkpoint_path), "--out", str(tmp_path / "a" / "b" / "loco")])
    assert f"folder {str(tmp_path / 'a')!r} does not exist; create it first" in msg
    assert list(tmp_path.iterdir()) == []
    export_cli.main([str(checkpoint_path), "--out", str(tmp_path / "exported" / "loco")])
    assert f"made folder {tmp_path / 'exported'}" in capsys.readouterr().out
    assert (tmp_path / "exported" / "loco" / "policy.onnx").is_file()


def test_a_model_of_another_task_needs_force(checkpoint_path, tmp_path):
    out = tmp_path / "shield"
    out.mkdir()
    (out / "export.json").write_text(json.dumps({"family": "shield", "task": "shield"}))
    (out / "policy.onnx").write_text("shield graph")
    with pytest.raises(ReasanError, match="holds a shield model .* pass --force"):
        export_run(checkpoint_path, out)
    assert sorted(p.name for p in out.iterdir()) == ["export.json", "policy.onnx"]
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
