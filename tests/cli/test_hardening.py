"""Issue 18, the command line: inputs that never end, standard input, signals, empty report
paths, property names two specs share, fmt on VNN-LIB, and the README's example."""

from __future__ import annotations

import csv
import io
import json
import os
import re
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import jsonschema
import pytest

from ivspec.cli import ExitCode
from ivspec.cli.specs import byte_count
from ivspec.lang import MAX_SPEC_BYTES
from ivspec.selection import short_names
from tests.cli.conftest import QUICK, REPO

SCHEMA = json.loads((REPO / "docs" / "report.schema.json").read_text())
HEADER = "inputs pos in [-2, 2] -> [-1, 1], vel in [-1, 1]\noutputs left, stay, right\n"
VERIFIED = (
    HEADER + "\nproperty p:\n    pos in [-2, -1.6] and vel in [-0.3, 0.3] => argmax == right\n"
)
VIOLATED = HEADER + "\nproperty p:\n    pos in [-0.5, 0.5] => argmax == stay\n"


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def feed_stdin(monkeypatch, data: bytes) -> None:
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(data), encoding="utf-8"))


@pytest.fixture
def fifo(tmp_path):
    """A FIFO with a spec's suffix that nobody writes: opening it for reading blocks."""
    path = tmp_path / "pipe.ivs"
    os.mkfifo(path)
    return path


# --- item 1: only regular files are read, and at most --max-spec-size of them -------------


def _spec_commands(model, spec):
    return {
        "lint": ["lint", spec],
        "fmt": ["fmt", spec],
        "check": ["check", model, spec],
        "plot": ["plot", model, spec, "-p", "p", "--dims", "pos,vel", "-o", "map.png"],
        "export": ["export", spec, "--vnnlib", "out"],
    }


@pytest.mark.parametrize("command", ["lint", "fmt", "check", "plot", "export"])
def test_a_fifo_as_spec_is_refused_unread(cli, no_engine, deadline, model, fifo, command):
    call = cli(*_spec_commands(model, fifo)[command])
    assert call.code == ExitCode.BAD_INPUT, call.err
    assert "error[E101]: cannot read" in call.err and "not a regular file" in call.err
    assert "Traceback" not in call.err


@pytest.mark.parametrize("command", ["lint", "fmt"])
def test_a_device_as_spec_is_refused_unread(cli, deadline, model, command):
    call = cli(*_spec_commands(model, "/dev/zero")[command])
    assert call.code == ExitCode.BAD_INPUT
    assert "/dev/zero" in call.err and "not a regular file" in call.err


def test_the_python_api_refuses_pipes_and_applies_the_cap(deadline, model, fifo, tmp_path):
    import ivspec
    from ivspec.errors import SpecError
    from ivspec.lang import open_problems, open_spec

    for source in (fifo, str(fifo), "/dev/zero"):  # a str spec is a path, never text
        with pytest.raises(SpecError) as info:
            ivspec.check(model, source)
        assert info.value.diagnostics[0].code == "E101"
        assert "not a regular file" in info.value.diagnostics[0].message
    spec = write(tmp_path / "a.ivs", VERIFIED)
    for load in (open_spec, open_problems):
        with pytest.raises(SpecError, match="larger than 100 bytes"):
            load(spec, max_bytes=100)
    assert len(open_problems(spec, max_bytes=len(VERIFIED))) == 1


def test_check_refuses_a_device_without_a_spec_suffix(cli, no_engine, deadline, model):
    call = cli("check", model, "/dev/zero")
    assert call.code == ExitCode.BAD_INPUT and "E902" in call.err


@pytest.mark.parametrize("command", ["check", "info", "export", "evaluate"])
def test_a_fifo_as_model_is_refused_unopened(cli, no_engine, deadline, props, tmp_path, command):
    pipe = tmp_path / "model.onnx"
    os.mkfifo(pipe)
    argv = {
        "check": ["check", pipe, props],
        "info": ["info", pipe],
        "export": ["export", props, "--vnnlib", tmp_path / "out", "--model", pipe],
        "evaluate": ["evaluate", pipe],
    }[command]
    call = cli(*argv)
    assert call.code == ExitCode.BAD_INPUT
    assert "error[M001]: cannot read model" in call.err and "not a regular file" in call.err


def test_a_fifo_as_training_log_is_refused_unopened(cli, deadline, tmp_path):
    pipe = tmp_path / "train_log.csv"
    os.mkfifo(pipe)
    for run in (pipe, tmp_path):  # the log, or the run folder holding it
        call = cli("train", "curves", run, "--out", tmp_path / "c.png")
        assert call.code == ExitCode.BAD_INPUT
        assert "T001" in call.err and "not a regular file" in call.err


def test_a_folder_of_specs_still_works_and_skips_pipes(cli, model, tmp_path):
    write(tmp_path / "specs" / "a.ivs", VERIFIED)
    os.mkfifo(tmp_path / "specs" / "pipe.ivs")
    call = cli("check", model, tmp_path / "specs", "--quiet")
    assert call.code == ExitCode.OK, call.err
    assert "1 property: 1 verified" in call.out


def test_a_spec_over_the_cap_is_refused_before_reading(cli, no_engine, model, tmp_path):
    big = tmp_path / "big.ivs"
    with big.open("wb") as handle:  # sparse: 1 byte over the default cap costs no disk
        handle.truncate(MAX_SPEC_BYTES + 1)
    for argv in (["lint", big], ["fmt", big], ["check", model, big]):
        call = cli(*argv)
        assert call.code == ExitCode.BAD_INPUT
        assert "larger than 64 MiB, the limit on a spec" in call.err
        assert "--max-spec-size" in call.err


def test_max_spec_size_is_a_flag(cli, model, tmp_path):
    spec = write(tmp_path / "a.ivs", VERIFIED)
    size = spec.stat().st_size
    call = cli("lint", spec, "--max-spec-size", str(size - 1))
    assert call.code == ExitCode.BAD_INPUT and f"larger than {size - 1:,} bytes" in call.err
    assert cli("lint", spec, "--max-spec-size", str(size)).code == ExitCode.OK
    call = cli("check", model, spec, "--max-spec-size", "1K", "--quiet")
    assert call.code == ExitCode.OK, call.err


@pytest.mark.parametrize(
    "text, value",
    [
        ("1", 1),
        ("65536", 65536),
        ("64M", 64 * 2**20),
        ("2k", 2048),
        ("1G", 2**30),
        ("8MiB", 8 * 2**20),
    ],
)
def test_byte_count(text, value):
    assert byte_count(text) == value


@pytest.mark.parametrize("text", ["0", "-1", "1.5M", "lots", "", "64T"])
def test_bad_byte_count_exits_3(cli, text):
    call = cli("lint", "x.ivs", "--max-spec-size", text)
    assert call.code == ExitCode.BAD_INPUT
    assert "argument --max-spec-size: expected a size in bytes >= 1" in call.err


class Endless(io.RawIOBase):
    """Standard input that never ends (``ivspec lint - < /dev/zero``), counting what is read."""

    def __init__(self) -> None:
        self.read_bytes = 0

    def readable(self) -> bool:
        return True

    def readinto(self, buffer) -> int:
        buffer[:] = b"\n" * len(buffer)
        self.read_bytes += len(buffer)
        return len(buffer)


def test_endless_stdin_stops_at_the_cap(cli, monkeypatch):
    endless = Endless()
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(endless))
    call = cli("lint", "-", "--max-spec-size", "100K")
    assert call.code == ExitCode.BAD_INPUT
    assert "<stdin>:1:1: error[E101]: cannot read <stdin>: larger than 102,400 bytes" in call.err
    assert endless.read_bytes <= 100 * 1024 + 1


# --- item 2: '-' is standard input ---------------------------------------------------------


def test_lint_fmt_and_check_read_stdin(cli, monkeypatch, model):
    feed_stdin(monkeypatch, VERIFIED.encode())
    assert cli("lint", "-").code == ExitCode.OK
    feed_stdin(monkeypatch, b"inputs x in [0,1]\noutputs y[2]\nproperty p: x in [0,1] => y0<y1\n")
    call = cli("fmt", "-")
    assert call.code == ExitCode.OK and "    x in [0, 1] => y0 < y1\n" in call.out
    feed_stdin(monkeypatch, VERIFIED.encode())
    assert cli("fmt", "--check", "-").code == ExitCode.OK
    feed_stdin(monkeypatch, VERIFIED.encode())
    call = cli("check", model, "-", "--quiet")
    assert call.code == ExitCode.OK, call.err


def test_stdin_diagnostics_name_it_stdin(cli, monkeypatch):
    feed_stdin(monkeypatch, (HEADER + "property p: pos in [0, 1] => y9 > left\n").encode())
    call = cli("lint", "-")
    assert call.code == ExitCode.BAD_INPUT
    assert call.err.startswith("<stdin>:3:")
    feed_stdin(monkeypatch, b"inputs x in [0,1]\n")
    call = cli("fmt", "--check", "-")
    assert call.code == ExitCode.OK or call.err.startswith("<stdin>")


def test_stdin_as_vnnlib(cli, monkeypatch, model, props, tmp_path):
    assert cli("export", props, "--vnnlib", tmp_path / "v").code == ExitCode.OK
    text = (tmp_path / "v" / "far_left_pushes_right.vnnlib").read_bytes()
    feed_stdin(monkeypatch, text)
    assert cli("lint", "-").code == ExitCode.BAD_INPUT  # read as .ivs by default
    feed_stdin(monkeypatch, text)
    assert cli("lint", "--stdin-format", "vnnlib", "-").code == ExitCode.OK
    feed_stdin(monkeypatch, text)
    call = cli("check", model, "-", "--stdin-format", "vnnlib", "--json", tmp_path / "r.json")
    assert call.code == ExitCode.OK, call.err  # as the .ivs property: VERIFIED
    data = json.loads((tmp_path / "r.json").read_text())
    jsonschema.validate(data, SCHEMA)
    assert [s["path"] for s in data["specs"]] == ["<stdin>"]


def test_stdin_given_twice_exits_3(cli, no_engine, model):
    for argv in (["lint", "-", "-"], ["check", model, "-", "-"]):
        call = cli(*argv)
        assert call.code == ExitCode.BAD_INPUT and "E902" in call.err


def test_stdin_has_the_same_cap(cli, monkeypatch):
    feed_stdin(monkeypatch, VERIFIED.encode())
    call = cli("fmt", "-", "--max-spec-size", "10")
    assert call.code == ExitCode.BAD_INPUT and "larger than 10 bytes" in call.err


# --- item 3: SIGTERM acts like Ctrl-C ------------------------------------------------------


def test_sigterm_stops_cleanly_and_writes_every_report(tmp_path):
    """A slow measure run receives SIGTERM once it is checking: every report is written
    with what was decided, and the exit code follows the usual rule."""
    reports = {
        flag: tmp_path / name
        for flag, name in [
            ("--json", "r.json"),
            ("--junit", "r.xml"),
            ("--counterexamples", "c.csv"),
            ("--unsafe-areas", "u.npz"),
            ("--vnncomp", "v.txt"),
        ]
    }
    argv = [
        sys.executable,
        "-m",
        "ivspec",
        "check",
        str(QUICK / "model.onnx"),
        str(QUICK / "props.ivs"),
        "--mode",
        "measure",
        "--timeout",
        "600",
    ]
    for flag, path in reports.items():
        argv += [flag, str(path)]
    env = {**os.environ, "CI": "1"}
    proc = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=REPO
    )
    started = time.monotonic()
    seen = ""
    while "checking" not in seen:  # plain progress: "[1/4] name: checking (budget ...)"
        line = proc.stderr.readline()
        assert line, f"ivspec ended before checking: {seen}"
        seen += line
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    err = seen + err
    assert time.monotonic() - started < 120
    assert "stopping on SIGTERM: reporting what was decided so far" in err
    assert "interrupted: the verdicts above are what was decided before SIGTERM" in err
    data = json.loads(reports["--json"].read_text())
    jsonschema.validate(data, SCHEMA)
    reasons = [p["reason"] for p in data["properties"]]
    assert len(reasons) == 4 and reasons[-1] == "interrupted", reasons  # never reached
    violated = any(p["verdict"] == "violated" for p in data["properties"])
    assert proc.returncode == (ExitCode.VIOLATED if violated else ExitCode.UNKNOWN), err
    assert "4 properties:" in out
    for path in reports.values():
        assert path.exists() and path.stat().st_size > 0
    assert len(list(ET.parse(reports["--junit"]).getroot().iter("testcase"))) == 4


def test_sigterm_outside_the_engine_acts_like_ctrl_c(props):
    """Before the engine starts (or in any other command) SIGTERM is a KeyboardInterrupt:
    the usual message and exit 2, not a death by signal."""
    code = (
        "import signal, sys\n"
        "import ivspec.cli.lint as lint\n"
        "from ivspec.cli import main\n"
        "lint.lint_file = lambda *a: signal.raise_signal(signal.SIGTERM)\n"
        f"sys.exit(int(main(['lint', {str(props)!r}])))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=REPO
    )
    assert proc.returncode == ExitCode.UNKNOWN, proc.stderr
    assert "interrupted: nothing decided is reported" in proc.stderr


def test_main_restores_the_sigterm_handler(cli, props):
    before = signal.getsignal(signal.SIGTERM)
    assert cli("lint", props).code == ExitCode.OK
    assert signal.getsignal(signal.SIGTERM) is before


def test_interrupt_handles_sigterm_and_restores_handlers():
    from ivspec.cli.progress import Interrupt

    before = signal.getsignal(signal.SIGTERM)
    err = io.StringIO()
    with Interrupt(err) as interrupt:
        signal.raise_signal(signal.SIGTERM)
        assert interrupt.is_set and interrupt.cause == "SIGTERM"
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGTERM)
    assert signal.getsignal(signal.SIGTERM) is before
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert "stopping on SIGTERM" in err.getvalue()


# --- item 4: an empty report path ----------------------------------------------------------


@pytest.mark.parametrize(
    "flag", ["--json", "--junit", "--counterexamples", "--unsafe-areas", "--vnncomp"]
)
def test_an_empty_report_path_is_named_so(cli, no_engine, model, props, flag):
    call = cli("check", model, props, flag, "")
    assert call.code == ExitCode.BAD_INPUT
    assert f"error[E906]: cannot write '': {flag} was given an empty path" in call.err
    assert "folder" not in call.err


@pytest.mark.parametrize(
    "argv",
    [
        ["plot", "{model}", "{props}", "-p", "centred_stays", "--dims", "pos,vel", "-o", ""],
        ["export", "{props}", "--vnnlib", ""],
        ["evaluate", "{model}", "--json", ""],
    ],
)
def test_other_empty_output_paths(cli, no_engine, model, props, argv):
    call = cli(*[a.format(model=model, props=props) for a in argv])
    assert call.code == ExitCode.BAD_INPUT
    assert "E906" in call.err and "empty path" in call.err


# --- item 5: a property name two specs share -----------------------------------------------


def test_shared_names_are_qualified_in_every_report(cli, model, tmp_path):
    a = write(tmp_path / "a.ivs", VERIFIED)
    b = write(tmp_path / "b.ivs", VIOLATED)
    out = {name: tmp_path / name for name in ("r.json", "r.xml", "c.csv", "v.txt")}
    call = cli(
        "check",
        model,
        a,
        b,
        "--json",
        out["r.json"],
        "--junit",
        out["r.xml"],
        "--counterexamples",
        out["c.csv"],
        "--vnncomp",
        out["v.txt"],
    )
    assert call.code == ExitCode.VIOLATED, call.err
    rows = [line.split()[0] for line in call.out.splitlines()[2:4]]
    assert rows == ["a.ivs::p", "b.ivs::p"]
    data = json.loads(out["r.json"].read_text())
    jsonschema.validate(data, SCHEMA)
    assert [p["name"] for p in data["properties"]] == ["a.ivs::p", "b.ivs::p"]
    assert [Path(p["spec"]).name for p in data["properties"]] == ["a.ivs", "b.ivs"]
    cases = ET.parse(out["r.xml"]).getroot().iter("testcase")
    assert [(c.get("classname"), c.get("name")) for c in cases] == [
        ("a", "a.ivs::p"),
        ("b", "b.ivs::p"),
    ]
    with out["c.csv"].open() as handle:
        assert {row["property"] for row in csv.DictReader(handle)} == {"b.ivs::p"}
    assert out["v.txt"].read_text().startswith("sat\n")  # the VNN-COMP file names none


def test_unshared_names_stay_bare(cli, model, props, tmp_path):
    a = write(tmp_path / "a.ivs", VERIFIED)
    call = cli("check", model, a, props, "--quiet", "--json", tmp_path / "r.json")
    names = [p["name"] for p in json.loads((tmp_path / "r.json").read_text())["properties"]]
    assert names[0] == "p" and "centred_stays" in names, call.err


def test_property_globs_match_bare_and_qualified_names(cli, model, tmp_path):
    a = write(tmp_path / "a.ivs", VERIFIED)
    b = write(tmp_path / "b.ivs", VIOLATED)
    call = cli("check", model, a, b, "-p", "p", "--quiet")
    assert "2 properties" in call.out
    call = cli("check", model, a, b, "-p", "a.ivs::p", "--quiet")
    assert call.code == ExitCode.OK and "1 property: 1 verified" in call.out
    call = cli("check", model, a, b, "-p", "b.ivs::*", "--quiet")
    assert call.code == ExitCode.VIOLATED


def test_the_same_file_twice_is_checked_once(cli, model, tmp_path):
    a = write(tmp_path / "a.ivs", VERIFIED)
    call = cli("check", model, a, tmp_path / "." / "a.ivs", tmp_path, "--quiet")
    assert call.code == ExitCode.OK and "1 property: 1 verified" in call.out


def test_two_files_of_one_name_in_two_folders(cli, model, tmp_path):
    write(tmp_path / "x" / "p.ivs", VERIFIED)
    write(tmp_path / "y" / "p.ivs", VERIFIED)
    call = cli("check", model, tmp_path, "--json", tmp_path / "r.json", "--quiet")
    assert call.code == ExitCode.OK, call.err
    names = [p["name"] for p in json.loads((tmp_path / "r.json").read_text())["properties"]]
    assert names == ["x/p.ivs::p", "y/p.ivs::p"]


def test_short_names():
    assert short_names(["/s/a.ivs", "/s/b.ivs"]) == ["a.ivs", "b.ivs"]
    assert short_names(["/s/x/p.ivs", "/s/y/p.ivs", "q.ivs"]) == ["x/p.ivs", "y/p.ivs", "q.ivs"]
    assert short_names(["<stdin>", "a.ivs"]) == ["<stdin>", "a.ivs"]


# --- item 6: fmt formats .ivs only ---------------------------------------------------------


@pytest.mark.parametrize("name", ["x.vnnlib", "X.VNNLIB"])
def test_fmt_refuses_vnnlib_clearly(cli, tmp_path, name):
    spec = write(tmp_path / name, "; a comment\n(declare-const X_0 Real)\n")
    for argv in (["fmt", spec], ["fmt", "--check", spec]):
        call = cli(*argv)
        assert call.code == ExitCode.BAD_INPUT
        assert "error[E902]: fmt formats .ivs files only" in call.err
        assert "unexpected character" not in call.err


# --- item 8: the README's first example is canonical ---------------------------------------


def readme_example() -> str:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = text.split("## A first example", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```ivs\n(.*?)```", section, re.S)
    assert len(blocks) == 1
    return blocks[0]


def test_readme_first_example_is_canonical_and_clean(cli, tmp_path):
    spec = write(tmp_path / "props.ivs", readme_example())
    call = cli("fmt", "--check", spec)
    assert call.code == ExitCode.OK, call.err
    call = cli("lint", spec)
    assert (call.code, call.err) == (ExitCode.OK, "")
