"""The stderr progress bar: live on a terminal, one final line otherwise, the same output every run."""

from __future__ import annotations

import io

import pytest

from sawyer_trace.progress import Progress


class FakeTerminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def run(stream, total=200, steps=(1,) * 200, **kwargs) -> str:
    with Progress(total, "IK solve", unit="waypoints", stream=stream, **kwargs) as bar:
        for step in steps:
            bar.update(step)
    return stream.getvalue()


def test_not_a_terminal_prints_only_the_final_line(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    assert run(io.StringIO()) == "IK solve: 200/200 waypoints\n"


def test_ci_silences_the_live_bar(monkeypatch):
    monkeypatch.setenv("CI", "true")
    assert run(FakeTerminal()) == "IK solve: 200/200 waypoints\n"


def test_terminal_redraws_once_per_percent_and_is_deterministic(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    first, second = run(FakeTerminal()), run(FakeTerminal())
    assert first == second
    frames = first.split("\r")
    # one frame per whole percentage, 0 % … 100 % (200 updates), then the final line clears the bar
    assert sum("%" in f for f in frames) == 101
    assert frames[-1] == "\x1b[2KIK solve: 200/200 waypoints\n"
    assert "[###############---------------]  50%  100/200 waypoints" in first


def test_disabled_and_interrupted(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    assert run(io.StringIO(), enabled=False) == ""
    stream = io.StringIO()
    with pytest.raises(KeyboardInterrupt):
        with Progress(10, "sim", stream=stream) as bar:
            bar.update(3)
            raise KeyboardInterrupt
    assert stream.getvalue() == "sim: 3/10, interrupted\n"


def test_finish_closes_at_the_count_reached(monkeypatch):
    # a search bounded by 3,000 steps that ended after 1,250: the final line says 1250/1250, not 1250/3000
    monkeypatch.delenv("CI", raising=False)
    stream = io.StringIO()
    bar = Progress(3000, "stroke order", unit="strokes looked at", stream=stream)
    bar.set(1250)
    bar.finish("4 passes")
    bar.close()  # once only
    assert stream.getvalue() == "stroke order: 1250/1250 strokes looked at, 4 passes\n"
