"""Progress bars go to stderr only when it is a terminal and --quiet was not given (reasan.progress)."""

from __future__ import annotations

import io
import sys

import pytest

from reasan import progress
from reasan.eval.walk import Segment, run_tour
from reasan.policies.runners import TorchOnnxPolicy

TOUR = (Segment("forward 0.5", (0.5, 0.0, 0.0), 1.0),)


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.fixture
def policy(exported):
    return TorchOnnxPolicy(exported / "policy.onnx", batch=1)


@pytest.fixture(autouse=True)
def _not_quiet():
    yield
    progress.set_quiet(False)


def test_a_terminal_gets_a_bar_in_simulated_seconds_with_an_eta(policy, monkeypatch):
    screen = Terminal()
    monkeypatch.setattr(sys, "stderr", screen)
    run_tour(policy, segments=TOUR)
    drawn = screen.getvalue()
    # done/total [elapsed<remaining]; how far it got before the bar was cleared depends on tqdm's refresh timing
    assert "walk tour" in drawn and "/1.0 sim s" in drawn and "<" in drawn


def test_quiet_or_a_pipe_gets_no_bar(policy, monkeypatch):
    screen = Terminal()
    monkeypatch.setattr(sys, "stderr", screen)
    progress.set_quiet(True)
    run_tour(policy, segments=TOUR)
    assert screen.getvalue() == ""
    progress.set_quiet(False)
    pipe = io.StringIO()
    monkeypatch.setattr(sys, "stderr", pipe)
    run_tour(policy, segments=TOUR)
    assert pipe.getvalue() == ""


def test_play_takes_quiet(monkeypatch, capsys):
    from reasan.cli.play import main

    with pytest.raises(SystemExit):
        main(["--help"])
    assert "--quiet" in capsys.readouterr().out
