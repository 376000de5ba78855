"""Command-line entry points; each catches ReasanError and exits 2 with a one-line message, and Ctrl-C
(exit 130, as shells expect) with one line instead of a traceback."""

from __future__ import annotations

import functools
import sys

from reasan.errors import ReasanError


def user_errors(main):
    """Print ReasanError as a single line and exit 2, and an interrupt as a single line and exit 130."""

    @functools.wraps(main)
    def wrapper(argv=None):
        try:
            return main(argv)
        except ReasanError as err:
            print(f"error: {err}", file=sys.stderr)
            sys.exit(2)
        except KeyboardInterrupt as err:  # a CLI may re-raise it with what it left behind
            print(f"interrupted{f'; {err}' if str(err) else ''}", file=sys.stderr)
            sys.exit(130)

    return wrapper
