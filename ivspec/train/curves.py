"""Success-rate curves of several training runs (A against B, several seeds) as a PNG."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ivspec.errors import IvspecError
from ivspec.train.log import LogRow, read_log


@dataclass(frozen=True)
class Run:
    """One training run's curve."""

    label: str
    """Its group in the plot (runs with one label share a colour and a mean curve)."""
    rows: tuple[LogRow, ...]
    """Its log rows."""
    source: str = ""
    """Where it was read from."""


def read_run(path: str | Path, label: str | None = None) -> Run:
    """A run from its output directory (``train_log.csv`` and ``config.json``) or its CSV log.

    The label defaults to the config's ``label`` (``A`` or ``B`` from the CLI), else the
    directory's name.
    """
    path = Path(path)
    log = path / "train_log.csv" if path.is_dir() else path
    if label is None:
        config = log.parent / "config.json"
        try:
            label = json.loads(config.read_text()).get("label") or None
        except (OSError, ValueError, AttributeError):
            label = None
        label = label or log.parent.name
    rows = tuple(read_log(log))
    if not rows:
        raise IvspecError(f"training log {log} has no rows yet", code="T005")
    return Run(label=label, rows=rows, source=str(log))


def plot_curves(
    runs: Iterable[Run],
    path: str | Path,
    *,
    metric: str = "success_rate",
    title: str = "Training success rate",
) -> Path:
    """Plot ``metric`` (a :class:`LogRow` column) against episodes, a thin line per run and
    a bold mean per label, to the PNG file ``path``."""
    runs = list(runs)
    if not runs:
        raise IvspecError("no runs to plot", code="T006")
    if metric not in LogRow.__dataclass_fields__:
        raise IvspecError(f"unknown log column {metric!r}", code="T007")
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise IvspecError(
            "plotting needs matplotlib: pip install 'ivspec[plot]'", code="T008"
        ) from None

    figure = Figure(figsize=(7, 4.2), dpi=120)
    axes = figure.add_subplot()
    labels = sorted({run.label for run in runs})
    colours = {label: f"C{k}" for k, label in enumerate(labels)}
    for label in labels:
        group = [run for run in runs if run.label == label]
        for run in group:
            x, y = _series(run, metric)
            axes.plot(x, y, color=colours[label], alpha=0.35, linewidth=0.9)
        mean_x, mean_y = _mean(group, metric)
        seeds = f" ({len(group)} runs)" if len(group) > 1 else ""
        axes.plot(mean_x, mean_y, color=colours[label], linewidth=2.2, label=f"{label}{seeds}")
    axes.set_xlabel("episodes")
    axes.set_ylabel(metric.replace("_", " "))
    if metric.endswith("success_rate"):
        axes.set_ylim(-0.02, 1.02)
    axes.set_title(title)
    axes.grid(alpha=0.3)
    axes.legend(loc="lower right")
    figure.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, format="png")
    return path


def _series(run: Run, metric: str) -> tuple[np.ndarray, np.ndarray]:
    x = np.array([row.episodes for row in run.rows], dtype=float)
    y = np.array([getattr(row, metric) for row in run.rows], dtype=float)
    keep = ~np.isnan(y)
    return x[keep], y[keep]


def _mean(group: list[Run], metric: str) -> tuple[np.ndarray, np.ndarray]:
    """The mean over runs where every run has a value (up to the shortest run)."""
    series = [_series(run, metric) for run in group]
    end = min(x[-1] if len(x) else -math.inf for x, _ in series)
    grid = np.unique(np.concatenate([x[x <= end] for x, _ in series]))
    if grid.size == 0:
        return grid, grid
    return grid, np.mean([np.interp(grid, x, y) for x, y in series], axis=0)
