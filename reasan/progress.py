"""Progress bars on stderr for the long runs (scenarios, benchmarks, estimator data and training): tqdm, drawn only
when stderr is a terminal and ``--quiet`` was not given, so logs, pipes and tests get the plain lines alone."""

from __future__ import annotations

import sys

from tqdm import tqdm

_quiet = False
"""Set by the CLIs' --quiet (set_quiet): no bar, whatever stderr is."""


def set_quiet(quiet: bool) -> None:
    global _quiet
    _quiet = quiet


def enabled() -> bool:
    """Whether bars are drawn: callers print their periodic log lines only when they are not."""
    return not _quiet and sys.stderr.isatty()


def bar(total: float | None, desc: str, unit: str = "it", initial: float = 0, bar_format: str | None = None,
        disable: bool = False) -> tqdm:
    """A bar of ``total`` units with rate and ETA; when bars are off (or ``disable``), one whose calls do nothing
    (its ``disable`` is then True). Use it as a context manager so that its line is cleared if the run fails."""
    return tqdm(total=total, desc=desc, unit=unit, initial=initial, disable=disable or not enabled(), leave=False,
                dynamic_ncols=True, file=sys.stderr, bar_format=bar_format)


def sim_bar(total_s: float, desc: str) -> tqdm:
    """A bar in simulated seconds: update it with each step's dt."""
    return bar(round(total_s, 3), desc, unit="sim s",
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]")


def write(line: str) -> None:
    """Print ``line`` on stdout without breaking the bars drawn on stderr."""
    tqdm.write(line, file=sys.stdout)
    sys.stdout.flush()
