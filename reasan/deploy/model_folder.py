"""Writing a model folder safely: build it beside the target, check it, then swap it in whole.

A kill at any moment leaves either the old folder or the new one complete (an interrupted swap is
finished by the next export), never a new ``policy.onnx`` beside an old ``policy.pt``; a folder that
holds a model of another family or task is replaced only when the caller forces it. Only the files an
earlier export wrote (its export.json lists them) are ever replaced: a folder holding anything else is
refused, forced or not, so that notes, runs or a project beside them are never deleted.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

from reasan.errors import ReasanError

SUMMARY_FILE = "export.json"
EXPORT_FILES = frozenset({SUMMARY_FILE, "policy.onnx", "policy_int8.onnx", "policy.pt", "estimator.onnx",
                          "estimator_step.onnx", "estimator.pt"})
"""Every name an export writes; an export.json without its "files" list (older exports) owns these."""


def staging_folder(out_dir: Path) -> Path:
    """A fresh hidden folder next to ``out_dir`` (same file system, so the final rename is atomic)."""
    out_dir = Path(out_dir)
    _check_location(out_dir)
    out_dir.parent.mkdir(exist_ok=True)  # at most one level: _check_location refuses more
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


def exported_files(out_dir: Path) -> set[str]:
    """Names in ``out_dir`` that an earlier export wrote: its export.json's "files" (older exports: EXPORT_FILES)."""
    summary = Path(out_dir) / SUMMARY_FILE
    try:
        files = json.loads(summary.read_text()).get("files")
    except (OSError, json.JSONDecodeError, AttributeError):
        files = None
    if not isinstance(files, list):
        return set(EXPORT_FILES) if summary.is_file() else set()
    return {str(name) for name in files} | {SUMMARY_FILE}


def foreign_entries(out_dir: Path) -> list[str]:
    """What ``out_dir`` holds that no earlier export wrote (folders end in '/'); [] for a missing folder."""
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        return []
    owned = exported_files(out_dir)
    return sorted(p.name + "/" if p.is_dir() else p.name for p in out_dir.iterdir()
                  if p.is_dir() or p.name not in owned)


def _check_location(out_dir: Path, source: Path | None = None, flag: str = "--out") -> None:
    """``out_dir`` must be a folder of its own: not a file, not the working folder or one above it, not the run
    being exported (or a folder above it), and at most its parent may be missing."""
    flag = f"{flag} {str(out_dir)!r}"
    if out_dir.exists() and not out_dir.is_dir():
        raise ReasanError(f"{flag} is a file; give a folder (e.g. exported/loco)")
    target, cwd = out_dir.resolve(), Path.cwd().resolve()
    if target == cwd or target in cwd.parents:
        raise ReasanError(f"{flag} is the working folder or holds it; give a folder of its own, e.g. exported/loco")
    if source is not None:
        source = Path(source).resolve()
        if target == source or target in source.parents:
            raise ReasanError(f"{flag} holds the run being exported ({str(source)!r}); give a folder of its own, "
                              f"e.g. exported/loco")
    missing = next((p for p in reversed(target.parents) if not p.is_dir()), None)  # the uppermost one
    if missing is not None and missing.exists():
        raise ReasanError(f"{flag}: {str(missing)!r} is a file, not a folder")
    if missing is not None and missing != target.parent:
        raise ReasanError(f"{flag}: folder {str(missing)!r} does not exist; create it first (export makes at most "
                          f"the one folder above it)")


def check_replaceable(out_dir: Path, family: str, task: str, force: bool, source: Path | None = None,
                      flag: str = "--out") -> None:
    """Before any work: ``out_dir`` may hold nothing but an earlier export's files (forced or not), and a model of
    another family or task is replaced only when forced; ``source`` (the checkpoint) may not lie inside it."""
    out_dir = Path(out_dir)
    _check_location(out_dir, source, flag)
    foreign = foreign_entries(out_dir)
    if foreign:
        shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5 else "")
        raise ReasanError(f"{flag} {str(out_dir)!r} holds what no export wrote ({shown}); export replaces only an "
                          f"earlier export's files, even with --force: choose a new or empty {flag}, or move those out")
    old = existing_model(out_dir)
    if old is None or force:
        return
    if old.get("family") != family or old.get("task") not in (None, task):  # older estimator exports name no task
        raise ReasanError(f"{str(out_dir)!r} holds a {old.get('family')} model (task {old.get('task')!r}); refusing to "
                          f"replace it with a {family} model (task {task!r}): choose another --out or pass --force")


def publish(staged: Path, out_dir: Path, summary: dict) -> dict:
    """Write ``summary`` (with the list of files it describes) as the staged folder's export.json and swap the
    folder in; return the summary with the files it ``replaced`` and those of the earlier export it ``dropped``."""
    files = sorted({p.name for p in staged.iterdir()} | {SUMMARY_FILE})
    summary = {**summary, "files": files}
    (staged / SUMMARY_FILE).write_text(json.dumps(summary, indent=2) + "\n")
    replaced = sorted(name for name in files if (Path(out_dir) / name).exists())
    return {**summary, "replaced": replaced, "dropped": swap_in(staged, out_dir)}


def swap_in(staged: Path, out_dir: Path) -> list[str]:
    """Replace ``out_dir`` by the checked folder ``staged``; return the earlier export's files the new one lacks.
    The old folder is deleted whole, so one holding anything no export wrote is refused (nothing moved)."""
    out_dir = Path(out_dir)
    dropped: list[str] = []
    if out_dir.is_dir():
        foreign = foreign_entries(out_dir)
        if foreign:  # checked before the work too; this guards the deletion itself
            raise ReasanError(f"--out {str(out_dir)!r} holds what no export wrote ({', '.join(foreign)}); "
                              f"left as it was")
        new_names = {p.name for p in staged.iterdir()}
        dropped = sorted(p.name for p in out_dir.iterdir() if p.name not in new_names)
        old = _previous(out_dir)
        os.replace(out_dir, old)
        os.replace(staged, out_dir)
        shutil.rmtree(old)
    else:
        os.replace(staged, out_dir)
    return dropped
