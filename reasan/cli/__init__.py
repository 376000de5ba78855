"""Command-line entry points; each catches ReasanError and exits 2 with a one-line message."""

from __future__ import annotations

import functools
import sys

from reasan.errors import ReasanError


def user_errors(main):
    """Print ReasanError as a single line and exit 2 instead of a traceback."""

    @functools.wraps(main)
    def wrapper(argv=None):
        try:
            return main(argv)
        except ReasanError as err:
            print(f"error: {err}", file=sys.stderr)
            sys.exit(2)

    return wrapper
