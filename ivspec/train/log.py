"""The training log: one CSV row per window of finished episodes (100 by default)."""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path

from ivspec.errors import IvspecError


@dataclass(frozen=True)
class LogRow:
    """One window of ``log_every`` consecutive finished training episodes."""

    episodes: int
    """Episodes finished so far, this window included."""
    env_steps: int
    """Environment steps taken so far (all batched environments together)."""
    wall_s: float
    """Seconds since training started."""
    success_rate: float
    """Share of this window's episodes that reached the target (exploration included)."""
    mean_return: float
    """Mean undiscounted return of the window's episodes."""
    mean_length: float
    """Mean episode length, in steps."""
    limit_violations: float
    """Mean number of limit-violating actions per episode."""
    epsilon: float
    """Exploration rate at the end of the window."""
    gamma: float
    """Discount factor at the end of the window."""
    loss: float
    """Mean Huber loss of the gradient steps since the previous row (nan before learning)."""
    greedy_success_rate: float
    """Success rate of the greedy policy on fresh episodes, when it was evaluated at this
    row (``DDQNConfig.eval_every``); nan otherwise."""


FIELDS = tuple(f.name for f in fields(LogRow))


class LogWriter:
    """Writes rows as they come, flushing each, so a crashed run keeps its curve."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._file = self.path.open("w", newline="")
        self._writer = csv.writer(self._file)
        self._writer.writerow(FIELDS)
        self._file.flush()

    def write(self, row: LogRow) -> None:
        self._writer.writerow([_cell(getattr(row, name)) for name in FIELDS])
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def _cell(value: float | int) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)  # round-trips exactly
    return str(value)


def read_log(path: str | Path) -> list[LogRow]:
    """The rows of a training log written by :func:`ivspec.train.train`."""
    path = Path(path)
    try:
        with path.open(newline="") as handle:
            records = list(csv.DictReader(handle))
    except OSError as exc:
        raise IvspecError(f"cannot read training log {path}: {exc.strerror}", code="T001") from None
    rows = []
    for line, record in enumerate(records, start=2):
        try:
            rows.append(_row(record))
        except (KeyError, TypeError, ValueError):
            raise IvspecError(
                f"{path}:{line}: not a training log row (expected the columns {', '.join(FIELDS)})"
            ) from None
    return rows


def _row(record: Mapping[str, str]) -> LogRow:
    values = {}
    for f in fields(LogRow):
        text = record[f.name]
        if f.type == "int":
            values[f.name] = int(text)
        else:
            values[f.name] = float(text) if text != "" else math.nan
    return LogRow(**values)
