"""Rendering the engine's progress snapshots on stderr, and stopping on Ctrl-C.

Three renderings of one stream of :class:`~ivspec.engine.result.Progress`:

- ``tty`` (stderr is a terminal and ``CI`` is unset): one live line per property,
  rewritten in place with ``\\r``, replaced by the property's result line when it ends;
- ``plain`` (piped, or ``CI`` set): a line when a property starts, a heartbeat line at most
  every ``heartbeat_s`` seconds, and its result line; no colour, no cursor movement;
- ``quiet``: nothing.

The renderer is the engine's progress callback: it returns False once :class:`Interrupt`
has been set (by Ctrl-C or SIGTERM), so the engine stops cleanly and reports what it
decided.
"""

from __future__ import annotations

import os
import shutil
import signal
import sys
import time
from typing import Literal, TextIO

from ivspec.engine.result import Progress, PropertyResult

Style = Literal["tty", "plain", "quiet"]


def choose_style(stream: TextIO, quiet: bool) -> Style:
    if quiet:
        return "quiet"
    isatty = getattr(stream, "isatty", None)
    if isatty is not None and isatty() and not os.environ.get("CI"):
        return "tty"
    return "plain"


def _elapsed(seconds: float) -> str:
    return f"{seconds:.1f}s" if seconds < 600 else f"{seconds / 60:.1f}min"


def describe(p: Progress) -> str:
    """``[1/3] name  1,234 sub-areas  87.5% decided  0 counterexamples  1.2s / 60s``; once
    something is proven unsafe, the bracket: ``87.5% safe  0.4% unsafe  12.1% undecided``."""
    if p.unsafe > 0:
        safe = max(0.0, p.decided - p.unsafe)
        undecided = max(0.0, 1.0 - p.decided)
        decided = (
            f"{100 * safe:.1f}% safe  {100 * p.unsafe:.1f}% unsafe  "
            f"{100 * undecided:.1f}% undecided"
        )
    else:
        decided = f"{100 * p.decided:.1f}% decided"
    cex = "counterexample" if p.counterexamples == 1 else "counterexamples"
    return (
        f"[{p.index + 1}/{p.total}] {p.property}  {p.subareas:,} sub-areas  {decided}  "
        f"{p.counterexamples} {cex}  {_elapsed(p.elapsed_s)} / {_elapsed(p.budget_s)}"
    )


SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM") if hasattr(signal, name))
"""The signals that ask for a clean stop: Ctrl-C, and SIGTERM (a CI job cancelled,
``timeout`` expiring), which acts exactly like it."""


def signal_name(signum: int) -> str:
    return "Ctrl-C" if signum == signal.SIGINT else signal.Signals(signum).name


class Interrupt:
    """Set by the first Ctrl-C (SIGINT) or SIGTERM; a second one aborts at once
    (KeyboardInterrupt). The previous handlers come back on exit."""

    def __init__(self, stream: TextIO = sys.stderr) -> None:
        self.stream = stream
        self.is_set = False
        self.cause = "Ctrl-C"
        """What set it: ``Ctrl-C`` or the signal's name (``SIGTERM``)."""
        self._previous: dict[int, object] = {}

    def _handle(self, signum, frame) -> None:
        if self.is_set:
            raise KeyboardInterrupt
        self.is_set = True
        self.cause = signal_name(signum)
        print(
            f"\n{self._stopping()}: reporting what was decided so far "
            f"({self.cause} again to abort)",
            file=self.stream,
            flush=True,
        )

    def _stopping(self) -> str:
        return "stopping" if self.cause == "Ctrl-C" else f"stopping on {self.cause}"

    def __enter__(self) -> Interrupt:
        for signum in SIGNALS:
            try:
                self._previous[signum] = signal.signal(signum, self._handle)
            except ValueError:  # not the main thread: no handler, signals behave as usual
                break
        return self

    def __exit__(self, *exc) -> None:
        for signum, previous in self._previous.items():
            signal.signal(signum, previous)
        self._previous = {}


class ProgressRenderer:
    """The progress callback: renders snapshots and says whether to go on.

    Call it with every :class:`Progress`; call :meth:`done` with each property's result as
    it ends (its line replaces the live one), and :meth:`finish` once at the end.
    """

    def __init__(
        self,
        stream: TextIO,
        style: Style,
        interrupt: Interrupt | None = None,
        *,
        min_interval_s: float = 0.1,
        heartbeat_s: float = 30.0,
        clock=time.monotonic,
    ) -> None:
        self.stream = stream
        self.style = style
        self.interrupt = interrupt
        self.min_interval_s = min_interval_s
        self.heartbeat_s = heartbeat_s
        self.clock = clock
        self._last: Progress | None = None
        self._shown_at = -float("inf")
        self._width = 0
        """Length of the live line on screen (tty); 0 when none is."""

    def __call__(self, p: Progress) -> bool:
        if self._last is None or (p.index, p.property) != (self._last.index, self._last.property):
            self._open(p)
        else:
            gap = self.min_interval_s if self.style == "tty" else self.heartbeat_s
            if self.clock() - self._shown_at >= gap:
                self._show(p)
        self._last = p
        return not (self.interrupt is not None and self.interrupt.is_set)

    def done(self, result: PropertyResult, index: int, total: int) -> None:
        """A property ended: its result line (verdict, volumes, first counterexample)."""
        from ivspec.report.text import property_line

        self._end_line(property_line(result, index, total))
        self._last = None

    def finish(self) -> None:
        """End a live line left open (the run stopped between properties)."""
        if self._width:
            self._write("\n")
            self._width = 0
        self._last = None

    def _open(self, p: Progress) -> None:
        if self._width:
            self._write("\n")
            self._width = 0
        if self.style == "plain":
            self._write(
                f"[{p.index + 1}/{p.total}] {p.property}: checking "
                f"(budget {_elapsed(p.budget_s)})\n"
            )
            self._shown_at = self.clock()
        else:
            self._show(p)

    def _show(self, p: Progress) -> None:
        self._shown_at = self.clock()
        if self.style == "tty":
            self._live(describe(p))
        elif self.style == "plain":
            self._write(describe(p) + "\n")

    def _live(self, text: str, *, clip: bool = True) -> None:
        if clip:  # a wrapped line cannot be rewritten in place
            text = text[: max(20, shutil.get_terminal_size((100, 24)).columns - 1)]
        pad = max(0, self._width - len(text))
        self._width = len(text)
        self._write("\r" + text + " " * pad)

    def _end_line(self, text: str) -> None:
        if self.style == "tty" and self._width:
            self._live(text, clip=False)
            self._write("\n")
            self._width = 0
        else:
            self._write(text + "\n")

    def _write(self, text: str) -> None:
        if self.style == "quiet":
            return
        self.stream.write(text)
        self.stream.flush()
