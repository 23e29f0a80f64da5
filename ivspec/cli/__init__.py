"""The ``ivspec`` command line. The only part of ivspec that prints.

Each sub-command is a module of this package with ``register(subparsers)``,
which adds its parser and sets ``run=`` to a function ``run(args) -> ExitCode``.
"""

from __future__ import annotations

import argparse
import enum
import importlib
import os
import signal
import sys
import traceback
from collections.abc import Sequence

from ivspec.errors import IvspecError


class ExitCode(enum.IntEnum):
    OK = 0
    """Every property VERIFIED (or within its tolerated violation rate); lint clean."""
    VIOLATED = 1
    """Some property VIOLATED (fmt --check: the file is not canonical)."""
    UNKNOWN = 2
    """None VIOLATED, some UNKNOWN."""
    BAD_INPUT = 3
    """Unreadable or invalid spec or model, bad flags, a spec that does not fit the model."""
    INTERNAL = 4
    """A bug in ivspec."""


COMMANDS = ("lint", "fmt", "info", "export", "check", "plot", "train", "evaluate")
"""Sub-command modules of this package, in the order ``--help`` lists them."""


class UsageError(Exception):
    """Bad flags: argparse would exit 2, ivspec exits 3."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(f"{message}\n{self.format_usage().rstrip()}")


def build_parser() -> argparse.ArgumentParser:
    from ivspec import __version__

    parser = _Parser(prog="ivspec", description="Verify properties of neural-network policies.")
    parser.add_argument("--version", action="version", version=f"ivspec {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    subparsers.required = True
    for name in COMMANDS:
        importlib.import_module(f"ivspec.cli.{name}").register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> ExitCode:
    """Run ``ivspec`` with ``argv`` (default: ``sys.argv[1:]``) and return its exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as exc:
        _tell(f"error: {exc}")
        return ExitCode.BAD_INPUT
    except SystemExit as exc:  # --help and --version
        return ExitCode.OK if not exc.code else ExitCode.BAD_INPUT
    previous = _terminate_as_interrupt()
    try:
        return ExitCode(args.run(args))
    except IvspecError as exc:
        _tell(exc.render())
        return ExitCode.BAD_INPUT
    except BrokenPipeError:  # the reader went away (`ivspec ... | head`): stop quietly
        _silence(sys.stdout)  # keep the interpreter's final flush from failing again
        _tell("error: output closed before ivspec finished")
        return ExitCode.BAD_INPUT
    except OSError as exc:  # a full disk, an unreadable or unwritable path: the environment
        _tell(f"error: {exc}")
        return ExitCode.BAD_INPUT
    except KeyboardInterrupt:  # Ctrl-C / SIGTERM outside the engine's clean stop (or twice)
        _tell("\ninterrupted: nothing decided is reported")
        return ExitCode.UNKNOWN
    except Exception:  # noqa: BLE001 - a bug: say so, with the traceback to report
        _tell("internal error in ivspec (please report it):\n" + traceback.format_exc())
        return ExitCode.INTERNAL
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _tell(text: str) -> None:
    """``text`` on stderr; where stderr is closed there is nobody to tell, and the exit
    code says what happened."""
    try:
        print(text, file=sys.stderr, flush=True)
    except (OSError, ValueError):
        _silence(sys.stderr)


def _silence(stream) -> None:
    """Point a closed stream at /dev/null, so that the interpreter's final flush of what it
    still buffers cannot fail (and turn the exit code into 120)."""
    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), stream.fileno())
    except (OSError, ValueError):
        pass


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _terminate_as_interrupt():
    """SIGTERM acts as Ctrl-C does (a KeyboardInterrupt; during ``check``'s engine run, a
    clean stop, see :class:`ivspec.cli.progress.Interrupt`). Returns the previous handler,
    or None where none could be set (not the main thread, no SIGTERM)."""
    if not hasattr(signal, "SIGTERM"):
        return None
    try:
        return signal.signal(signal.SIGTERM, _raise_interrupt)
    except ValueError:  # not the main thread
        return None


def console_main() -> None:
    sys.exit(int(main()))
