"""Command-line entry points; each catches ReasanError and exits 2 with a one-line message, and Ctrl-C
(exit 130, as shells expect) with one line instead of a traceback."""

from __future__ import annotations

import functools
import sys

from reasan.errors import ReasanError


def user_errors(main):
    """Print ReasanError as a single line and exit 2, and an interrupt as a single line and exit 130; after a run
    that simulated, print how often MuJoCo warned (reasan.sim.mujoco_log)."""

    @functools.wraps(main)
    def wrapper(argv=None):
        _mujoco_log("reset")
        try:
            result = main(argv)
        except ReasanError as err:
            print(f"error: {err}", file=sys.stderr)
            sys.exit(2)
        except KeyboardInterrupt as err:  # a CLI may re-raise it with what it left behind
            print(f"interrupted{f'; {err}' if str(err) else ''}", file=sys.stderr)
            sys.exit(130)
        line = _mujoco_log("summary_line")
        if line is not None:
            print(line)
        return result

    return wrapper


def _mujoco_log(function: str):
    """Call reasan.sim.mujoco_log's ``function`` where a simulation loaded it (looked up, not imported: the
    robot-side CLIs never load MuJoCo); None otherwise."""
    log = sys.modules.get("reasan.sim.mujoco_log")
    return getattr(log, function)() if log is not None else None
