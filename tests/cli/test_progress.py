"""The progress renderings: live line on a terminal, plain lines in CI, nothing when quiet."""

from __future__ import annotations

import io

import pytest

from ivspec.cli.progress import Interrupt, ProgressRenderer, choose_style, describe
from ivspec.engine.result import Progress, Verdict
from tests.cli import reports


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def snap(index: int, subareas: int, decided: float, t: float, name: str = "p") -> Progress:
    return Progress(
        property=name,
        index=index,
        total=2,
        subareas=subareas,
        decided=decided,
        counterexamples=1 if decided > 0.5 else 0,
        elapsed_s=t,
        budget_s=60.0,
    )


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def finished(name: str):
    prob = reports.problem(name, [-1, -1], [1, 1], [0, 0, 0], 1.0)
    return reports.result(prob, Verdict.VERIFIED, subareas=4096, time_s=1.0)


def feed(renderer: ProgressRenderer, clock: Clock) -> None:
    for t, p in [
        (0, snap(0, 0, 0, 0)),
        (0.5, snap(0, 1000, 0.25, 0.5)),
        (0.55, snap(0, 1100, 0.3, 0.55)),
        (1.0, snap(0, 4096, 1.0, 1.0)),
    ]:
        clock.now = t
        assert renderer(p) is True
    renderer.done(finished("p"), 0, 2)
    clock.now = 1.1
    assert renderer(snap(1, 0, 0.0, 0.0, "q")) is True
    renderer.finish()


DONE = (
    "[1/2] p: VERIFIED, safe 100%, unsafe 0%, undecided 0%, failure rate 0%, 4,096 sub-areas, 1.00s"
)


def test_describe():
    assert describe(snap(0, 1234, 0.875, 1.23)) == (
        "[1/2] p  1,234 sub-areas  87.5% decided  1 counterexample  1.2s / 60.0s"
    )


def test_style_follows_the_terminal_and_ci(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    assert choose_style(Terminal(), quiet=False) == "tty"
    assert choose_style(io.StringIO(), quiet=False) == "plain"
    assert choose_style(Terminal(), quiet=True) == "quiet"
    monkeypatch.setenv("CI", "true")
    assert choose_style(Terminal(), quiet=False) == "plain"


def test_tty_rewrites_one_line_per_property():
    stream, clock = Terminal(), Clock()
    feed(ProgressRenderer(stream, "tty", clock=clock), clock)
    text = stream.getvalue()
    lines = text.split("\n")
    assert len(lines) == 3 and lines[2] == ""  # one finished line per property
    first = lines[0].split("\r")[1:]
    # shown at start, at 0.5 s, throttled at 0.55 s, at 1.0 s, then the result over it
    assert [s.split("  ")[1] for s in first[:-1]] == [
        "0 sub-areas",
        "1,000 sub-areas",
        "4,096 sub-areas",
    ]
    assert first[-1] == DONE
    # the live line of q was left open by the run's end and is closed by finish()
    assert lines[1].startswith("\r[2/2] q  0 sub-areas")
    assert "\x1b" not in text


def test_plain_has_no_cursor_movement():
    stream, clock = io.StringIO(), Clock()
    feed(ProgressRenderer(stream, "plain", clock=clock), clock)
    assert stream.getvalue().splitlines() == [
        "[1/2] p: checking (budget 60.0s)",
        DONE,
        "[2/2] q: checking (budget 60.0s)",
    ]
    assert "\r" not in stream.getvalue()


def test_plain_heartbeat():
    stream, clock = io.StringIO(), Clock()
    renderer = ProgressRenderer(stream, "plain", heartbeat_s=30, clock=clock)
    renderer(snap(0, 0, 0, 0))
    clock.now = 31
    renderer(snap(0, 10, 0.1, 31))
    assert stream.getvalue().splitlines()[1].startswith("[1/2] p  10 sub-areas")


def test_quiet_prints_nothing_but_still_stops():
    stream, clock = io.StringIO(), Clock()
    interrupt = Interrupt(io.StringIO())
    renderer = ProgressRenderer(stream, "quiet", interrupt, clock=clock)
    assert renderer(snap(0, 0, 0, 0)) is True
    interrupt.is_set = True
    assert renderer(snap(0, 5, 0.1, 0.1)) is False
    renderer.finish()
    assert stream.getvalue() == ""


def test_second_ctrl_c_aborts():
    err = io.StringIO()
    interrupt = Interrupt(err)
    interrupt._handle(2, None)
    assert interrupt.is_set and "Ctrl-C again to abort" in err.getvalue()
    with pytest.raises(KeyboardInterrupt):
        interrupt._handle(2, None)
