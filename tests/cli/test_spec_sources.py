"""Where specs come from: only regular files are read, at most --max-spec-size of them,
and '-' is standard input (with the same cap)."""

from __future__ import annotations

import io
import json
import os
import sys

import jsonschema
import pytest

from ivspec.cli import ExitCode
from ivspec.cli.specs import byte_count
from ivspec.lang import MAX_SPEC_BYTES
from tests.cli.conftest import REPO
from tests.cli.written import HEADER, VERIFIED, feed_stdin, write

SCHEMA = json.loads((REPO / "docs" / "report.schema.json").read_text())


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
