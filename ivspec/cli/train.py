"""``ivspec train panda --variant A|B --out DIR``: train the case study's DDQN policy.

``ivspec train curves RUN... --out FILE.png`` plots the success-rate curves of runs.
Progress goes to stderr (a ``\\r`` line on a terminal, a line per ``--log-every`` episodes
when piped or under CI); the summary goes to stdout.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from typing import TextIO

from ivspec.cli import ExitCode
from ivspec.cli.argtypes import fraction, non_negative_int, positive_int
from ivspec.cli.episodes import metres, percent
from ivspec.cli.progress import Interrupt, choose_style, signal_name
from ivspec.errors import IvspecError


def hidden_widths(text: str) -> tuple[int, ...]:
    """``--hidden``: comma-separated layer widths, each a whole number >= 1 (``128,128``)."""
    parts = [part.strip() for part in text.split(",")]
    if not all(part.isdigit() and int(part) >= 1 for part in parts):
        raise argparse.ArgumentTypeError(
            f"expected layer widths like 64,64 (whole numbers >= 1, comma-separated), got {text!r}"
        )
    return tuple(int(part) for part in parts)


def _settings(items: list[str], known: dict[str, object]) -> dict[str, object]:
    """``FIELD=VALUE`` pairs of ``--set``, each VALUE parsed as the type of its field's
    default in ``known`` (names to defaults: ``TrainConfig.field_defaults()``)."""
    out: dict[str, object] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip().replace("-", "_")
        if not sep or name not in known or name in ("out_dir", "label", "hidden"):
            raise IvspecError(
                f"--set {item!r}: expected FIELD=VALUE with FIELD a DDQNConfig or PandaRecipe "
                "field (see docs/training.md)",
                code="T009",
            )
        default = known[name]
        try:
            if isinstance(default, bool):
                if text.lower() not in ("true", "false", "1", "0", "on", "off"):
                    raise ValueError(text)
                value: object = text.lower() in ("true", "1", "on")
            elif default is not None:
                value = type(default)(float(text) if isinstance(default, int) else text)
                if isinstance(default, int) and value != float(text):
                    raise ValueError(text)
                if isinstance(value, float) and not math.isfinite(value):
                    raise ValueError(text)
            else:
                value = text
        except (ValueError, OverflowError):  # int(float("inf")) overflows
            raise IvspecError(
                f"--set {item!r}: {text!r} is not a valid {name}", code="T009"
            ) from None
        out[name] = value
    return out


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "train",
        help="train the Panda case study's DDQN policy, or plot training curves",
        description="Train the Panda case study's DDQN policy (model A: plain DDQN; model B: "
        "scaling discount factor and mixed exploration), or plot training curves.",
    )
    tasks = parser.add_subparsers(dest="task", metavar="TASK")
    tasks.required = True

    panda = tasks.add_parser(
        "panda",
        help="train on the Panda reaching task",
        description="Train a Double-DQN policy (9-64-64-12 unless --hidden says otherwise) "
        "on ivspec/PandaReach-v0 and export it to DIR/model.onnx.",
    )
    panda.add_argument(
        "--variant",
        required=True,
        type=str.upper,
        choices=("A", "B"),
        help="A: plain DDQN; B: the paper's two optimisations",
    )
    panda.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="where model.onnx, train_log.csv, checkpoint.pt, config.json, panda.json, "
        "result.json and curve.png go",
    )
    panda.add_argument(
        "--episodes", type=positive_int, metavar="N", help="training episodes (default 20000)"
    )
    panda.add_argument(
        "--seed", type=non_negative_int, default=0, help="seed of everything (default 0)"
    )
    panda.add_argument(
        "--n-envs",
        type=positive_int,
        metavar="N",
        help="environments stepped at once (default 16)",
    )
    panda.add_argument(
        "--max-steps",
        type=positive_int,
        metavar="N",
        help="episode time limit in steps (default 300)",
    )
    panda.add_argument(
        "--tolerance",
        type=metres,
        metavar="M",
        help="radius in metres where a training episode succeeds and ends (default: the "
        "recipe's 0.02; the greedy measurements stay at 0.05, --set eval_tolerance=M)",
    )
    panda.add_argument(
        "--eval-every",
        type=non_negative_int,
        metavar="N",
        help="measure the greedy policy every N episodes (a multiple of 100; default 0: off)",
    )
    panda.add_argument(
        "--controller-share",
        type=fraction,
        metavar="F",
        help="B: share of the random actions taken by the directional "
        "controller (default 0.25, the paper's)",
    )
    panda.add_argument(
        "--n-step",
        type=positive_int,
        metavar="N",
        help="n-step returns (an addition beyond the paper; see docs/training.md for the default)",
    )
    panda.add_argument(
        "--hidden",
        type=hidden_widths,
        metavar="W,W",
        help="hidden layer widths of the Q network (default 64,64: the shipped 9-64-64-12)",
    )
    panda.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        dest="settings",
        help="any other DDQNConfig or PandaRecipe field, e.g. --set learning_rate=1e-3 "
        "(repeatable)",
    )
    panda.add_argument(
        "--threads", type=positive_int, metavar="N", help="torch threads (default 1)"
    )
    panda.add_argument(
        "--log-every",
        type=positive_int,
        metavar="N",
        default=100,
        help="episodes per CSV row and per progress line when piped (default 100)",
    )
    panda.add_argument("--quiet", "-q", action="store_true", help="no progress display")
    panda.set_defaults(run=run_panda)

    curves = tasks.add_parser(
        "curves",
        help="plot the success-rate curves of training runs",
        description="Plot success rate against episodes for runs (their "
        "output directories or CSV logs), one colour per "
        "variant, a mean per variant.",
    )
    curves.add_argument("runs", nargs="+", metavar="RUN", help="a run's DIR or its train_log.csv")
    curves.add_argument("--out", required=True, metavar="FILE.png", help="the PNG to write")
    curves.add_argument(
        "--metric",
        default="success_rate",
        choices=(
            "success_rate",
            "greedy_success_rate",
            "mean_length",
            "mean_return",
            "limit_violations",
            "loss",
        ),
        help="the log column to plot (default success_rate)",
    )
    curves.set_defaults(run=run_curves)


def run_panda(args: argparse.Namespace) -> ExitCode:
    try:
        from ivspec.train.panda import TrainConfig, train_panda
    except ImportError as exc:
        raise IvspecError(
            f"training needs torch ({exc}): pip install 'ivspec[rl]'", code="T010"
        ) from None

    overrides = {"seed": args.seed, "out_dir": args.out, "log_every": args.log_every}
    for flag, name in (
        ("episodes", "episodes"),
        ("n_envs", "n_envs"),
        ("max_steps", "max_steps"),
        ("tolerance", "tolerance"),
        ("eval_every", "eval_every"),
        ("threads", "torch_threads"),
        ("controller_share", "controller_share"),
        ("n_step", "n_step"),
        ("hidden", "hidden"),
    ):
        if getattr(args, flag) is not None:
            overrides[name] = getattr(args, flag)
    overrides.update(_settings(args.settings, TrainConfig.field_defaults()))
    run = TrainConfig.for_variant(args.variant, **overrides)
    run.validate()
    config = run.ddqn
    with _TrainInterrupt(sys.stderr) as interrupt:
        renderer = TrainRenderer(
            sys.stderr, choose_style(sys.stderr, args.quiet), config.log_every, interrupt=interrupt
        )
        result = train_panda(run, renderer)
        renderer.finish()

    curve = None
    if result.log:
        try:
            from ivspec.train.curves import Run, plot_curves

            curve = plot_curves(
                [Run(config.label, result.log)],
                result.model_path.parent / "curve.png",
                title=f"Model {config.label}, seed {config.seed}",
            )
        except IvspecError:
            curve = None  # matplotlib missing: the CSV log is still there
    print(f"model: {result.model_path}")
    print(f"log: {result.log_path}" + (f"  curve: {curve}" if curve else ""))
    print(
        f"trained {config.label} (seed {config.seed}): {result.episodes:,} episodes, "
        f"{result.env_steps:,} env steps in {_duration(result.wall_s)} "
        f"({result.env_steps_per_s:,.0f} steps/s)"
    )
    line = f"success rate (last {config.log_every} episodes): {percent(result.success_rate)}"
    if not math.isnan(result.greedy_success_rate):
        line += f"; greedy: {percent(result.greedy_success_rate)}"
    if result.wall_to_95 is not None:
        line += f"; 95% first reached after {_duration(result.wall_to_95)}"
    print(line)
    if result.stopped:
        print(
            f"stopped early ({interrupt.cause}) after {result.episodes:,} of {config.episodes:,} "
            "episodes: the model is what was trained so far"
        )
    return ExitCode.OK


def run_curves(args: argparse.Namespace) -> ExitCode:
    from ivspec.train.curves import plot_curves, read_run

    for path in args.runs:  # by stat: a pipe or a device given as a log is never opened
        log = os.path.join(path, "train_log.csv") if os.path.isdir(path) else path
        if os.path.exists(log) and not os.path.isfile(log):
            raise IvspecError(f"cannot read training log {log}: not a regular file", code="T001")
    runs = [read_run(path) for path in args.runs]
    path = plot_curves(
        runs,
        args.out,
        metric=args.metric,
        title=f"{args.metric.replace('_', ' ')} of {len(runs)} runs",
    )
    print(f"wrote {path}")
    return ExitCode.OK


class _TrainInterrupt(Interrupt):
    """The first Ctrl-C (or SIGTERM) stops training cleanly (the model so far is exported);
    a second aborts."""

    def _handle(self, signum, frame) -> None:
        if self.is_set:
            raise KeyboardInterrupt
        self.is_set = True
        self.cause = signal_name(signum)
        print(
            f"\n{self._stopping()}: exporting the model trained so far "
            f"({self.cause} again to abort)",
            file=self.stream,
            flush=True,
        )


def _duration(seconds: float) -> str:
    return f"{seconds:.1f}s" if seconds < 120 else f"{seconds / 60:.1f}min"


def describe(p) -> str:
    """``episodes 1,200/20,000  success 43.0%  greedy 51.0%  eps 0.89  gamma 0.985  ...``."""
    text = f"episodes {p.episodes:,}/{p.total_episodes:,}  success {percent(p.success_rate)}"
    if not math.isnan(p.greedy_success_rate):
        text += f"  greedy {percent(p.greedy_success_rate)}"
    rate = p.env_steps / p.wall_s if p.wall_s > 0 else 0.0
    return (
        text + f"  eps {p.epsilon:.2f}  gamma {p.gamma:.3f}  {p.env_steps:,} steps "
        f"({rate:,.0f}/s)  {_duration(p.wall_s)}"
    )


class TrainRenderer:
    """The trainer's progress callback: a live ``\\r`` line on a terminal, a line per
    ``every`` episodes otherwise, nothing when quiet. It returns False (stop) once
    ``interrupt`` (Ctrl-C) is set."""

    def __init__(
        self,
        stream: TextIO,
        style: str,
        every: int,
        min_interval_s: float = 0.2,
        clock=time.monotonic,
        interrupt=None,
    ) -> None:
        self.stream, self.style, self.every = stream, style, every
        self.interrupt = interrupt
        self.min_interval_s, self.clock = min_interval_s, clock
        self._shown_at = -math.inf
        self._next_line = every
        self._width = 0
        self._last = None

    def __call__(self, p) -> bool:
        self._last = p
        self._render(p)
        return not (self.interrupt is not None and self.interrupt.is_set)

    def _render(self, p) -> None:
        if self.style == "tty":
            now = self.clock()
            if now - self._shown_at >= self.min_interval_s or p.episodes >= p.total_episodes:
                self._shown_at = now
                text = describe(p)
                self._write("\r" + text + " " * max(0, self._width - len(text)))
                self._width = len(text)
        elif self.style == "plain" and p.episodes >= self._next_line:
            self._write(describe(p) + "\n")
            self._next_line = (p.episodes // self.every + 1) * self.every

    def finish(self) -> None:
        if self.style == "tty" and self._last is not None:
            self._write("\n")

    def _write(self, text: str) -> None:
        self.stream.write(text)
        self.stream.flush()
