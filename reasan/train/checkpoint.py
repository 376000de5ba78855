"""Atomic training checkpoints and their lookup (a killed run never leaves a half-written file)."""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from pathlib import Path

import torch

from reasan.artifacts import policy_checkpoints
from reasan.errors import ReasanError



@contextlib.contextmanager
def deferred_interrupts():
    """Hold SIGINT and SIGTERM until the block is done, then deliver the first one that came: a second
    Ctrl-C during the final save must not leave the run without its last checkpoint."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, frame: received.append(signum))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if received:
            handler = previous[received[0]]
            if callable(handler):
                handler(received[0], None)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(received[0])


def save_atomic(obj: dict, path: Path) -> None:
    """torch.save to a temporary file in the same folder, fsync, then rename over ``path``; interrupts
    wait until the rename is done."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with deferred_interrupts():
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
    found = policy_checkpoints(run)
    if not found:
        raise ReasanError(f"no model_<iteration>.pt in {str(run)!r}; train first with reasan-train or pass the checkpoint file")
    return found[-1]


def load_checkpoint(path: Path, map_location="cpu") -> dict:
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=False)
    except Exception as err:  # corrupt or foreign file
        raise ReasanError(f"cannot read checkpoint {str(path)!r} ({type(err).__name__}); is it a reasan-train checkpoint?") from None
    if not isinstance(ckpt, dict) or "actor_state_dict" not in ckpt or "reasan" not in (ckpt.get("infos") or {}):
        raise ReasanError(f"{str(path)!r} is not a reasan-train checkpoint (no actor weights or reasan metadata)")
    return ckpt
