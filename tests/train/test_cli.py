"""``ivspec train`` and ``ivspec evaluate``: argv, exit code, stdout, stderr, files."""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass

import pytest

import ivspec.cli
from ivspec.cli import ExitCode, main
from ivspec.cli.train import TrainRenderer
from ivspec.train.ddqn import TrainProgress


def test_registered():
    assert {"train", "evaluate"} <= set(ivspec.cli.COMMANDS)


@pytest.fixture
def cli(capsys, monkeypatch):
    # only our sub-commands: the others are written in parallel and may not import yet
    monkeypatch.setattr(ivspec.cli, "COMMANDS", ("train", "evaluate"))
    monkeypatch.delenv("CI", raising=False)

    def run(*argv):
        capsys.readouterr()
        code = main([str(a) for a in argv])
        out = capsys.readouterr()
        return code, out.out, out.err

    return run


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("cli") / "run_b"


def test_train_then_evaluate_then_curves(cli, run_dir, tmp_path):
    code, out, err = cli(
        "train",
        "panda",
        "--variant",
        "b",
        "--episodes",
        "16",
        "--seed",
        "2",
        "--n-envs",
        "8",
        "--max-steps",
        "30",
        "--log-every",
        "8",
        "--controller-share",
        "0.5",
        "--out",
        run_dir,
    )
    assert code == ExitCode.OK, err
    assert out.startswith(f"model: {run_dir / 'model.onnx'}\n")
    assert "trained B (seed 2): 16 episodes" in out
    assert [line.split()[1] for line in err.splitlines()] == ["8/16", "16/16"]  # piped: lines
    for name in (
        "model.onnx",
        "train_log.csv",
        "checkpoint.pt",
        "config.json",
        "result.json",
        "curve.png",
    ):
        assert (run_dir / name).is_file(), name
    config = json.loads((run_dir / "config.json").read_text())
    assert config["gamma_schedule"] is True and config["controller_share"] == 0.5
    assert config["hidden"] == [64, 64]  # the shipped 9-64-64-12 by default
    assert json.loads((run_dir / "panda.json").read_text())["max_steps"] == 30

    report = tmp_path / "eval.json"
    code, out, err = cli(
        "evaluate", run_dir / "model.onnx", "--episodes", "3", "--max-steps", "20", "--json", report
    )
    assert code == ExitCode.OK, err
    assert "3 greedy episodes, tolerance 0.05 m, without the fine approach" in out
    assert "success rate" in out and "limit violations" in out
    summary = json.loads(report.read_text())
    assert summary["episodes"] == 3 and summary["mean_steps"] <= 20

    code, out, err = cli(
        "train", "curves", run_dir, run_dir / "train_log.csv", "--out", tmp_path / "c.png"
    )
    assert code == ExitCode.OK, err
    assert (tmp_path / "c.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    "argv",
    [
        ("train", "panda", "--variant", "C", "--out", "x"),
        ("train", "panda", "--variant", "A"),
        ("train", "panda", "--variant", "A", "--episodes", "0", "--out", "x"),
        ("evaluate", "m.onnx", "--tolerance", "-1"),
        ("train", "panda", "--variant", "B", "--controller-share", "2", "--out", "x"),
        ("train", "panda", "--variant", "A", "--hidden", "0,x", "--out", "x"),
        ("train", "panda", "--variant", "A", "--hidden", "64,0", "--out", "x"),
        ("train", "panda", "--variant", "A", "--hidden", "", "--out", "x"),
        ("train", "panda", "--variant", "A", "--hidden", "64,,64", "--out", "x"),
    ],
)
def test_bad_flags_exit_3(cli, argv):
    code, out, err = cli(*argv)
    assert code == ExitCode.BAD_INPUT
    assert err.startswith("error: ") and out == ""


def test_hidden_sets_the_network_widths(cli, tmp_path):
    import onnx

    out = tmp_path / "wide"
    code, _, err = cli(
        "train",
        "panda",
        "--variant",
        "a",
        "--hidden",
        "128, 32",
        "--episodes",
        "8",
        "--n-envs",
        "8",
        "--max-steps",
        "10",
        "--log-every",
        "8",
        "--quiet",
        "--out",
        out,
    )
    assert code == ExitCode.OK, err
    assert json.loads((out / "config.json").read_text())["hidden"] == [128, 32]
    weights = [t for t in onnx.load(str(out / "model.onnx")).graph.initializer if len(t.dims) == 2]
    assert [tuple(w.dims) for w in weights] == [(128, 9), (32, 128), (12, 32)]  # 9-128-32-12
    code, _, err = cli("train", "panda", "--variant", "a", "--hidden", "0,x", "--out", out)
    assert code == ExitCode.BAD_INPUT
    assert "--hidden" in err and "expected layer widths like 64,64" in err and "'0,x'" in err


def test_missing_model_exit_3(cli, tmp_path):
    code, out, err = cli("evaluate", tmp_path / "none.onnx", "--episodes", "1")
    assert code == ExitCode.BAD_INPUT
    assert "cannot read model" in err and "Traceback" not in err


def test_bad_eval_every_is_a_user_error(cli, tmp_path):
    code, _, err = cli(
        "train", "panda", "--variant", "A", "--eval-every", "150", "--out", tmp_path / "r"
    )
    assert code == ExitCode.BAD_INPUT
    assert "eval_every must be a multiple of log_every" in err


@dataclass
class _Clock:
    t: float = 0.0

    def __call__(self) -> float:
        return self.t


def _progress(episodes: int, total: int = 300) -> TrainProgress:
    return TrainProgress(
        episodes=episodes,
        total_episodes=total,
        env_steps=episodes * 100,
        wall_s=1.0 + episodes,
        success_rate=0.5,
        epsilon=0.3,
        gamma=0.95,
        greedy_success_rate=math.nan,
    )


def test_renderer_plain_prints_a_line_per_window():
    stream = io.StringIO()
    renderer = TrainRenderer(stream, "plain", 100)
    for episodes in (10, 60, 100, 130, 210, 300):
        renderer(_progress(episodes))
    renderer.finish()
    lines = stream.getvalue().splitlines()
    assert [line.split()[1] for line in lines] == ["100/300", "210/300", "300/300"]
    assert "success 50.0%" in lines[0] and "\r" not in stream.getvalue()


def test_renderer_tty_rewrites_one_line():
    stream, clock = io.StringIO(), _Clock()
    renderer = TrainRenderer(stream, "tty", 100, min_interval_s=1.0, clock=clock)
    renderer(_progress(10))
    renderer(_progress(20))  # too soon: not shown
    clock.t = 5.0
    renderer(_progress(30))
    renderer.finish()
    text = stream.getvalue()
    assert text.count("\r") == 2 and text.endswith("\n") and "20/300" not in text
    quiet = io.StringIO()
    TrainRenderer(quiet, "quiet", 100)(_progress(100))
    assert quiet.getvalue() == ""


def test_set_parses_fields_by_their_type():
    from ivspec.cli.train import _settings
    from ivspec.errors import IvspecError
    from ivspec.train.panda import TrainConfig

    known = TrainConfig.field_defaults()
    got = _settings(
        [
            "learning_rate=1e-3",
            "n_step=5",
            "gamma-end=0.97",
            "mixed_exploration=off",
            "batch_size=512",
            "limit_penalty=2",
        ],
        known,
    )
    assert got == {
        "learning_rate": 1e-3,
        "n_step": 5,
        "gamma_end": 0.97,
        "mixed_exploration": False,
        "batch_size": 512,
        "limit_penalty": 2.0,
    }
    assert isinstance(got["n_step"], int)
    for bad in (
        "nope=1",
        "n_step=2.5",
        "n_step",
        "gamma=x",
        "out_dir=/tmp",
        "hidden=8",
        "dueling=on",
        "recycle_tau=0.1",
        "replay_focus=3",
        "reference_rule=target",
        "episodes=inf",
        "episodes=1e400",
        "learning_rate=inf",
        "learning_rate=nan",
    ):
        with pytest.raises(IvspecError):
            _settings([bad], known)


def test_set_values_out_of_range_are_usage_errors(capsys):
    from ivspec.cli import main

    for setting in ("seed=-1", "episodes=inf", "learning_rate=1e400"):
        argv = ["train", "panda", "--variant", "A", "--set", setting, "--out", "x"]
        assert main(argv) == 3, setting
    err = capsys.readouterr().err
    assert "Traceback" not in err and "seed must not be negative" in err


def test_negative_seeds_are_usage_errors(capsys):
    from ivspec.cli import ExitCode, main

    assert main(["train", "panda", "--variant", "A", "--seed", "-3", "--out", "x"]) == 3
    assert main(["evaluate", "model.onnx", "--seed", "-1"]) == ExitCode.BAD_INPUT
    err = capsys.readouterr().err
    assert "expected a number >= 0" in err and "Traceback" not in err
