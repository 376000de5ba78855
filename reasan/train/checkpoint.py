"""Atomic training checkpoints and their lookup (a killed run never leaves a half-written file)."""

from __future__ import annotations

import os
import re
from pathlib import Path

import torch

from reasan.errors import ReasanError

_CKPT = re.compile(r"model_(\d+)\.pt$")


def save_atomic(obj: dict, path: Path) -> None:
    """torch.save to a temporary file in the same folder, fsync, then rename over ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as f:
            torch.save(obj, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def latest_checkpoint(run: Path) -> Path:
    """The checkpoint file itself, or the highest-iteration model_<it>.pt in a run folder."""
    run = Path(run)
    if run.is_file():
        return run
    if not run.is_dir():
        raise ReasanError(f"checkpoint or run folder {str(run)!r} does not exist; pass a run folder from runs/ or a .pt file")
    found = [(int(m.group(1)), p) for p in run.glob("model_*.pt") if (m := _CKPT.search(p.name))]
    if not found:
        raise ReasanError(f"no model_<iteration>.pt in {str(run)!r}; train first with reasan-train or pass the checkpoint file")
    return max(found)[1]


def load_checkpoint(path: Path, map_location="cpu") -> dict:
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=False)
    except Exception as err:  # corrupt or foreign file
        raise ReasanError(f"cannot read checkpoint {str(path)!r} ({type(err).__name__}); is it a reasan-train checkpoint?") from None
    if not isinstance(ckpt, dict) or "actor_state_dict" not in ckpt or "reasan" not in (ckpt.get("infos") or {}):
        raise ReasanError(f"{str(path)!r} is not a reasan-train checkpoint (no actor weights or reasan metadata)")
    return ckpt
