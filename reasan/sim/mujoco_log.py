"""MuJoCo's warnings go to Python logging and a count, never to a file in the user's working folder.

MuJoCo's default handler prints each warning and appends it to ./MUJOCO_LOG.TXT (an unstable world warns
once per reset). ``install`` routes them to the ``reasan.mujoco`` logger instead: the first at WARNING, the
rest at DEBUG (they are counted, and the CLIs print the count at the end of the run). It is called by every
sim backend; a handler the application set itself is kept.
"""

from __future__ import annotations

import logging
import threading

import mujoco

LOGGER = logging.getLogger("reasan.mujoco")
_lock = threading.Lock()  # MuJoCo's thread pool calls the handler from its workers
_count = 0
_first: str | None = None


def _on_warning(message: str) -> None:
    global _count, _first
    message = message.strip()
    with _lock:
        _count += 1
        first = _first is None
        if first:
            _first = message
    LOGGER.log(logging.WARNING if first else logging.DEBUG, "MuJoCo: %s", message)


def install() -> None:
    """Route MuJoCo's warnings here, unless the application installed a handler of its own."""
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_on_warning)


def warnings_seen() -> tuple[int, str | None]:
    """(number of MuJoCo warnings routed here since the last ``reset``, the first one's text)."""
    with _lock:
        return _count, _first


def reset() -> None:
    """Start counting afresh (each CLI run reports its own)."""
    global _count, _first
    with _lock:
        _count, _first = 0, None


def summary_line() -> str | None:
    """One line for the end of a run, or None when MuJoCo did not warn."""
    count, first = warnings_seen()
    if not count:
        return None
    return f"MuJoCo warned {count} time(s) (first: {first}); logged to the 'reasan.mujoco' logger"
