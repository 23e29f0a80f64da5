"""The success-rate curves of several runs, as PNG."""

from __future__ import annotations

import json

import pytest

from ivspec.errors import IvspecError
from ivspec.train.curves import Run, _mean, plot_curves, read_run
from ivspec.train.log import LogRow, LogWriter


def _rows(rates):
    return [
        LogRow(
            episodes=100 * (k + 1),
            env_steps=1000 * (k + 1),
            wall_s=float(k),
            success_rate=r,
            mean_return=0.0,
            mean_length=10.0,
            limit_violations=0.0,
            epsilon=0.1,
            gamma=0.99,
            loss=0.1,
            greedy_success_rate=float("nan"),
        )
        for k, r in enumerate(rates)
    ]


def _write_run(directory, label, rates):
    directory.mkdir()
    (directory / "config.json").write_text(json.dumps({"label": label}))
    writer = LogWriter(directory / "train_log.csv")
    for row in _rows(rates):
        writer.write(row)
    writer.close()
    return directory


def test_plot_runs_of_two_variants(tmp_path):
    runs = [
        read_run(_write_run(tmp_path / "a0", "A", [0.1, 0.2, 0.3])),
        read_run(_write_run(tmp_path / "a1", "A", [0.0, 0.3, 0.5, 0.6])),
        read_run(_write_run(tmp_path / "b0", "B", [0.4, 0.8, 0.97])),
    ]
    assert [run.label for run in runs] == ["A", "A", "B"]
    path = plot_curves(runs, tmp_path / "out" / "curves.png")
    data = path.read_bytes()
    assert data.startswith(b"\x89PNG\r\n\x1a\n") and len(data) > 5_000


def test_mean_stops_at_the_shortest_run():
    runs = [Run("A", tuple(_rows([0.0, 0.2, 0.4]))), Run("A", tuple(_rows([1.0, 0.8])))]
    x, y = _mean(runs, "success_rate")
    assert x.tolist() == [100, 200]
    assert y.tolist() == pytest.approx([0.5, 0.5])


def test_errors(tmp_path):
    with pytest.raises(IvspecError):
        plot_curves([], tmp_path / "x.png")
    with pytest.raises(IvspecError):
        read_run(tmp_path / "nowhere")
    (tmp_path / "bad.csv").write_text("episodes,foo\n1,2\n")
    with pytest.raises(IvspecError, match="bad.csv:2"):
        read_run(tmp_path / "bad.csv")
