"""Writing a model folder safely: build it beside the target, check it, then swap it in whole.

A kill at any moment leaves either the old folder or the new one complete (an interrupted swap is
finished by the next export), never a new ``policy.onnx`` beside an old ``policy.pt``; a folder that
holds a model of another family or task is replaced only when the caller forces it.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

from reasan.errors import ReasanError

SUMMARY_FILE = "export.json"


def staging_folder(out_dir: Path) -> Path:
    """A fresh hidden folder next to ``out_dir`` (same file system, so the final rename is atomic)."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ReasanError(f"--out {str(out_dir)!r} is a file; give a folder (e.g. models/loco)")
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    _finish_interrupted_swap(out_dir)
    for stale in out_dir.parent.glob(f".{out_dir.name}.new-*"):  # left by an export that was killed
        shutil.rmtree(stale, ignore_errors=True)
    staged = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.new-", dir=out_dir.parent))
    umask = os.umask(0)
    os.umask(umask)
    staged.chmod(0o777 & ~umask)  # mkdtemp makes it owner-only; the published folder is an ordinary one
    return staged


def _previous(out_dir: Path) -> Path:
    return out_dir.parent / f".{out_dir.name}.old"


def _finish_interrupted_swap(out_dir: Path) -> None:
    old = _previous(out_dir)
    if old.is_dir():
        if out_dir.exists():  # the new folder is in place: the old one only waited for deletion
            shutil.rmtree(old)
        else:  # killed between the two renames: put the old model back
            os.replace(old, out_dir)


def existing_model(out_dir: Path) -> dict | None:
    """family, task and iteration of the model already in ``out_dir`` (from its export summary), if any."""
    summary = Path(out_dir) / SUMMARY_FILE
    if not summary.is_file():
        return None
    try:
        data = json.loads(summary.read_text())
    except (OSError, json.JSONDecodeError):
        return {"family": "unknown", "task": "unknown"}
    return {key: data.get(key) for key in ("family", "task", "variant", "iteration")}


def check_replaceable(out_dir: Path, family: str, task: str, force: bool) -> None:
    """Refuse to replace a model of another family or task unless forced (before any work)."""
    old = existing_model(out_dir)
    if old is None or force:
        return
    if old.get("family") != family or old.get("task") not in (None, task):  # older estimator exports name no task
        raise ReasanError(f"{str(out_dir)!r} holds a {old.get('family')} model (task {old.get('task')!r}); refusing to "
                          f"replace it with a {family} model (task {task!r}): choose another --out or pass --force")


def publish(staged: Path, out_dir: Path, summary: dict) -> dict:
    """Write ``summary`` as the staged folder's export.json, swap the folder in; return the summary with the
    files it ``replaced`` and those of the old folder it ``dropped`` (they described the old model)."""
    (staged / SUMMARY_FILE).write_text(json.dumps(summary, indent=2) + "\n")
    replaced = sorted(p.name for p in staged.iterdir() if (Path(out_dir) / p.name).exists())
    return {**summary, "replaced": replaced, "dropped": swap_in(staged, out_dir)}


def swap_in(staged: Path, out_dir: Path) -> list[str]:
    """Replace ``out_dir`` by the checked folder ``staged``; return what the old folder held that the new
    one does not (reported by the caller: a card or a response fit of the old model is stale)."""
    out_dir = Path(out_dir)
    dropped: list[str] = []
    if out_dir.is_dir():
        new_names = {p.name for p in staged.iterdir()}
        dropped = sorted(p.name for p in out_dir.iterdir() if p.name not in new_names)
        old = _previous(out_dir)
        os.replace(out_dir, old)
        os.replace(staged, out_dir)
        shutil.rmtree(old)
    else:
        os.replace(staged, out_dir)
    return dropped
