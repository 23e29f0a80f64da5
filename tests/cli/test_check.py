"""``ivspec check`` end to end: argv, exit code, stdout and stderr, and every report file."""

from __future__ import annotations

import csv
import io
import json
import re
import signal
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from ivspec.cli import ExitCode
from ivspec.cli.common import MAX_UNIFORM
from ivspec.lang import open_problems
from ivspec.network import load_network
from tests.cli.conftest import REPO

SCHEMA = json.loads((REPO / "docs" / "report.schema.json").read_text())

HEADER = """\
inputs pos in [-2, 2] -> [-1, 1], vel in [-1, 1]
outputs left, stay, right
"""
HARD = (
    HEADER
    + """
property never_left_when_behind "true, but not provable on the whole box at once":
    pos in [-2, 0] and vel in [-1, 0.2] => argmax != left
"""
)


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def replay_violates(model: Path, spec: Path, name: str, x, y, case: int) -> None:
    """The point replays in onnxruntime to the recorded output and breaks the property."""
    net = load_network(model)
    problem = {p.name: p for p in open_problems(spec, net.n_inputs, net.n_outputs)}[name]
    out = net.run_onnx(np.asarray(x, dtype=np.float64))
    assert np.array_equal(out[0], np.asarray(y, dtype=np.float64))
    assert problem.cases[case].contains(np.asarray(x))[0]
    assert not problem.cases[case].holds(out)[0]


# --- exit codes and the rendering ---------------------------------------------------------


def test_violated_exits_1_with_table_and_plain_progress(cli, snapshot, model, props):
    call = cli("check", model, props)
    assert call.code == ExitCode.VIOLATED
    snapshot("check_quickstart", call)
    rows = {line.split()[0]: line for line in call.out.splitlines()[2:6]}
    assert set(rows) == {
        "far_left_pushes_right",
        "far_right_pushes_left",
        "never_left_when_left",
        "centred_stays",
    }
    assert "VIOLATED" in rows["centred_stays"]
    assert re.search(r"pos=-?[\d.]+(e-?\d+)?, vel=-?[\d.]+", rows["centred_stays"])
    assert re.search(
        r"4 properties: 3 verified, 1 violated, 0 unknown; model loaded in \S+\n\Z", call.out
    )
    # piped: plain lines, no carriage return, no colour or cursor codes
    assert "\r" not in call.err and "\x1b" not in call.err and "\x1b" not in call.out
    assert "[1/4] far_left_pushes_right: checking" in call.err


def test_all_verified_exits_0(cli, snapshot, model, props):
    call = cli("check", model, props, "--property", "far_*", "-p", "never_left_when_left")
    assert call.code == ExitCode.OK
    snapshot("check_verified", call)
    assert re.search(
        r"3 properties: 3 verified, 0 violated, 0 unknown; model loaded in \S+\n\Z", call.out
    )


def test_unknown_exits_2(cli, snapshot, model, tmp_path):
    spec = write(tmp_path, "hard.ivs", HARD)
    call = cli("check", model, spec, "--max-depth", "0")
    assert call.code == ExitCode.UNKNOWN
    snapshot("check_unknown", call)
    assert "UNKNOWN (depth)" in call.out
    # the same property is VERIFIED with room to split
    assert cli("check", model, spec, "--quiet").code == ExitCode.OK


def test_tolerated_violation_passes(cli, model, props, tmp_path):
    out = tmp_path / "r.json"
    call = cli(
        "check",
        model,
        props,
        "-p",
        "centred_stays",
        "--max-violation-rate",
        "0.9",
        "--timeout",
        "2",
        "--max-depth",
        "10",
        "--json",
        out,
    )
    assert call.code == ExitCode.OK, call.out + call.err
    assert "VIOLATED tolerated" in call.out
    assert "(1 tolerated)" in call.out
    data = json.loads(out.read_text())
    (prop,) = data["properties"]
    assert prop["verdict"] == "violated" and prop["tolerated"] and prop["passed"]
    assert 0 < prop["failure_rate"] <= 0.9
    assert data["options"]["max_violation_rate"] == 0.9
    # a stricter rate does not tolerate it
    strict = cli(
        "check",
        model,
        props,
        "-p",
        "centred_stays",
        "--max-violation-rate",
        "0.01",
        "--timeout",
        "2",
        "--max-depth",
        "10",
        "--quiet",
    )
    assert strict.code == ExitCode.VIOLATED


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.mark.parametrize("ci", [None, "true"])
def test_terminal_rendering_and_ci(monkeypatch, model, props, ci):
    from ivspec.cli import main

    if ci:
        monkeypatch.setenv("CI", ci)
    else:
        monkeypatch.delenv("CI", raising=False)
    monkeypatch.delenv("NO_COLOR", raising=False)
    out, err = Terminal(), Terminal()
    monkeypatch.setattr(sys, "stdout", out)
    monkeypatch.setattr(sys, "stderr", err)
    assert main(["check", str(model), str(props)]) == ExitCode.VIOLATED
    if ci:
        assert "\r" not in err.getvalue() and "\x1b" not in err.getvalue() + out.getvalue()
        assert "[1/4] far_left_pushes_right: checking" in err.getvalue()
    else:
        # the live line is rewritten in place and ends as the result line
        assert "\r[1/4] far_left_pushes_right  0 sub-areas" in err.getvalue()
        assert "\r[1/4] far_left_pushes_right: VERIFIED" in err.getvalue()
        assert ": checking" not in err.getvalue()
        assert "\x1b[32mVERIFIED\x1b[0m" in out.getvalue()
        assert "\x1b[31mVIOLATED\x1b[0m" in out.getvalue()


def test_uniform_is_a_measure_run(cli, model, props, tmp_path):
    out = tmp_path / "r.json"
    call = cli(
        "check",
        model,
        props,
        "-p",
        "centred_stays",
        "--uniform",
        "16",
        "--quiet",
        "--json",
        out,
        "--unsafe-areas",
        tmp_path / "a.npz",
    )
    assert call.code == ExitCode.VIOLATED
    (prop,) = json.loads(out.read_text())["properties"]
    assert prop["subareas"] == 16
    # the failure rate is the fraction of the 16 equal cells not proven safe
    assert prop["failure_rate"] * 16 == pytest.approx(prop["unsafe_subareas"])
    assert len(np.load(tmp_path / "a.npz")["lo"]) == prop["unsafe_subareas"]


def test_a_run_that_writes_no_areas_keeps_none_and_still_counts_them(
    cli, model, props, tmp_path, monkeypatch
):
    """Without --unsafe-areas the CLI drops each result's sub-areas as it comes (a measure
    run's take hundreds of MB a property); the JSON still counts them."""
    import ivspec.cli.check as check_cli

    kept = []
    real = check_cli.write_outputs

    def spy(args, report, *rest):
        kept.extend(len(r.unsafe_lo) for r in report.properties)
        return real(args, report, *rest)

    monkeypatch.setattr(check_cli, "write_outputs", spy)
    for areas in (True, False):
        out = tmp_path / f"{areas}.json"
        extra = ["--unsafe-areas", tmp_path / "a.npz"] if areas else []
        cli("check", model, props, "-p", "centred_stays", "--uniform", "16", "--quiet",
            "--json", out, *extra)  # fmt: skip
        (prop,) = json.loads(out.read_text())["properties"]
        assert prop["unsafe_subareas"] == len(np.load(tmp_path / "a.npz")["lo"]) > 0
    assert kept[0] > 0 and kept[1] == 0


def test_quiet_prints_only_the_summary(cli, snapshot, model, props):
    call = cli("check", model, props, "--quiet")
    assert call.code == ExitCode.VIOLATED
    snapshot("check_quiet", call)
    assert re.fullmatch(
        r"4 properties: 3 verified, 1 violated, 0 unknown; model loaded in \S+\n", call.out
    )
    assert call.err == ""


def test_folder_of_specs(cli, model, props, tmp_path):
    (tmp_path / "sub").mkdir()
    write(tmp_path / "sub", "b.ivs", props.read_text())
    write(tmp_path, "a.ivs", HARD)
    write(tmp_path, "notes.txt", "not a spec")
    json_path = tmp_path / "r.json"
    call = cli("check", model, tmp_path, "--json", json_path, "--quiet")
    assert call.code == ExitCode.VIOLATED
    data = json.loads(json_path.read_text())
    assert [Path(s["path"]).name for s in data["specs"]] == ["a.ivs", "b.ivs"]
    spec_of = {p["name"]: Path(p["spec"]).name for p in data["properties"]}
    assert spec_of["never_left_when_behind"] == "a.ivs"
    assert spec_of["centred_stays"] == "b.ivs"


def test_internal_error_exits_4(cli, monkeypatch, model, props):
    def broken(*args, **kwargs):
        raise RuntimeError("engine fell over")

    monkeypatch.setattr("ivspec.api.verify", broken)
    call = cli("check", model, props)
    assert call.code == ExitCode.INTERNAL
    assert call.out == ""
    assert call.err.startswith("internal error in ivspec (please report it):")
    assert "RuntimeError: engine fell over" in call.err


def test_ctrl_c_stops_cleanly_and_reports(cli, monkeypatch, model, props, tmp_path):
    from ivspec.cli import progress

    original = progress.ProgressRenderer.__call__

    def press_ctrl_c(self, p):
        signal.raise_signal(signal.SIGINT)
        return original(self, p)

    monkeypatch.setattr(progress.ProgressRenderer, "__call__", press_ctrl_c)
    json_path = tmp_path / "r.json"
    call = cli("check", model, props, "--json", json_path)
    assert call.code == ExitCode.UNKNOWN
    assert "stopping: reporting what was decided so far" in call.err
    assert "interrupted: the verdicts above" in call.err
    data = json.loads(json_path.read_text())
    jsonschema.validate(data, SCHEMA)
    assert [p["reason"] for p in data["properties"]] == ["interrupted"] * 4
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_uniform_with_a_timeout_reports_exact_undecided(cli, model, props, tmp_path):
    out = tmp_path / "r.json"
    call = cli(
        "check",
        model,
        props,
        "-p",
        "far_left_pushes_right",
        "--uniform",
        str(MAX_UNIFORM),
        "--timeout",
        "0.5",
        "--quiet",
        "--json",
        out,
        "--unsafe-areas",
        tmp_path / "a.npz",
    )
    assert call.code == ExitCode.UNKNOWN, call.err
    prop = json.loads(out.read_text())["properties"][0]
    volume = prop["volume"]
    assert volume["safe"] + volume["unsafe"] + volume["undecided"] == pytest.approx(1.0)
    assert volume["undecided"] > 0.99 and prop["reason"] == "timeout"
    areas = np.load(tmp_path / "a.npz")
    assert areas["lo"].shape[0] < 200_000  # slabs, not a billion cells


# --- bad input: exit 3 with a clear message -----------------------------------------------


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--mode", "fast"], "argument --mode: invalid choice: 'fast'"),
        (["--jobs", "0"], "argument --jobs/-j: expected a positive number, got 0"),
        (["--timeout", "soon"], "argument --timeout: expected seconds, got 'soon'"),
        (["--max-violation-rate", "2"], "expected a fraction in [0, 1], got 2"),
        (["--frobnicate"], "unrecognized arguments: --frobnicate"),
    ],
)
def test_bad_flags_exit_3(cli, model, props, argv, message):
    call = cli("check", model, props, *argv)
    assert call.code == ExitCode.BAD_INPUT
    assert call.err.startswith("error: ") and message in call.err
    assert "usage: ivspec" in call.err and "Traceback" not in call.err


def test_missing_model_and_spec_exit_3(cli, snapshot, model, props, tmp_path):
    call = cli("check", tmp_path / "nope.onnx", props)
    assert call.code == ExitCode.BAD_INPUT
    assert "error[E901]: model file not found: " in call.err
    call = cli("check", model, tmp_path / "nope.ivs")
    assert call.code == ExitCode.BAD_INPUT
    snapshot("check_missing_spec", call)
    empty = tmp_path / "empty"
    empty.mkdir()
    call = cli("check", model, empty)
    assert call.code == ExitCode.BAD_INPUT and "E902" in call.err


def test_unmatched_property_exits_3(cli, snapshot, model, props):
    call = cli("check", model, props, "-p", "far_*", "-p", "nothing_*")
    assert call.code == ExitCode.BAD_INPUT
    snapshot("check_unmatched_property", call)
    assert "no property matches 'nothing_*'" in call.err
    assert "centred_stays" in call.err


def test_spec_that_does_not_fit_the_model_exits_3(cli, snapshot, model, tmp_path):
    spec = write(
        tmp_path,
        "wide.ivs",
        """\
inputs x[3] in [0, 1]
outputs y[3]
property p: x0 in [0, 1] => y0 < [y1, y2]
""",
    )
    call = cli("check", model, spec)
    assert call.code == ExitCode.BAD_INPUT
    snapshot("check_size_mismatch", call)
    assert "Traceback" not in call.err
    assert re.search(r"3 inputs.*network has 2", call.err), call.err
    spec.write_text(
        HEADER.replace("left, stay, right", "left, right")
        + "property q: pos in [-2, 0] => left < right\n"
    )
    call = cli("check", model, spec)
    assert call.code == ExitCode.BAD_INPUT
    assert re.search(r"2 outputs.*network has 3", call.err), call.err


def test_bad_spec_and_bad_model_exit_3(cli, snapshot, model, props, tmp_path):
    spec = write(tmp_path, "typo.ivs", HEADER + "property p: pos in [-2, 0] => argmax == up\n")
    call = cli("check", model, spec)
    assert call.code == ExitCode.BAD_INPUT
    assert "typo.ivs:3:" in call.err and "'up'" in call.err
    broken = write(tmp_path, "broken.onnx", "not a model")
    call = cli("check", broken, props)
    assert call.code == ExitCode.BAD_INPUT
    snapshot("check_bad_model", call)
    assert "Traceback" not in call.err


def test_unwritable_report_exits_3(cli, model, props, tmp_path):
    call = cli("check", model, props, "--quiet", "--json", tmp_path / "no" / "dir" / "r.json")
    assert call.code == ExitCode.BAD_INPUT
    assert "error[E906]: cannot write" in call.err


# --- every report file ----------------------------------------------------------------------


def test_every_report_and_every_counterexample_replays(cli, model, props, tmp_path):
    paths = {k: tmp_path / f"out.{k}" for k in ("json", "xml", "csv", "npz", "txt")}
    call = cli(
        "check",
        model,
        props,
        "--mode",
        "measure",
        "--max-depth",
        "12",
        "--quiet",
        "--json",
        paths["json"],
        "--junit",
        paths["xml"],
        "--counterexamples",
        paths["csv"],
        "--unsafe-areas",
        paths["npz"],
        "--vnncomp",
        paths["txt"],
    )
    assert call.code == ExitCode.VIOLATED
    data = json.loads(paths["json"].read_text())
    jsonschema.validate(data, SCHEMA)
    assert data["model"]["path"] == str(model)
    assert data["model"]["sha256"] == load_network(model).sha256
    assert data["options"]["mode"] == "measure" and data["options"]["max_depth"] == 12
    by_name = {p["name"]: p for p in data["properties"]}
    bad = by_name["centred_stays"]
    assert bad["verdict"] == "violated" and bad["counterexamples"]
    total = sum(bad["volume"].values())
    assert total == pytest.approx(1.0)
    for cex in bad["counterexamples"]:
        replay_violates(model, props, "centred_stays", cex["input"], cex["output"], cex["case"])
        assert cex["raw_input"][0] == pytest.approx(2 * cex["input"][0])

    rows = list(csv.DictReader(paths["csv"].open()))
    assert len(rows) == len(bad["counterexamples"])
    for row in rows:
        x = [float(row["input_0"]), float(row["input_1"])]
        y = [float(row[f"output_{j}"]) for j in range(3)]
        replay_violates(model, props, row["property"], x, y, int(row["case"]))

    text = paths["txt"].read_text()
    assert text.startswith("sat\n((X_0 ")
    values = dict(re.findall(r"\(([XY]_\d+) ([^()\s]+)\)", text))
    replay_violates(
        model,
        props,
        "centred_stays",
        [float(values["X_0"]), float(values["X_1"])],
        [float(values[f"Y_{j}"]) for j in range(3)],
        0,
    )

    suite = ET.parse(paths["xml"]).getroot().find("testsuite")
    assert (suite.get("tests"), suite.get("failures"), suite.get("errors")) == ("4", "1", "0")
    failed = [c for c in suite.iter("testcase") if c.find("failure") is not None]
    assert [c.get("name") for c in failed] == ["centred_stays"]
    assert failed[0].get("classname") == "props"

    areas = np.load(paths["npz"])
    assert areas["property_names"].tolist() == list(by_name)
    k = list(by_name).index("centred_stays")
    mine = areas["property"] == k
    assert mine.sum() == bad["unsafe_subareas"] > 0
    assert (areas["property"] == k).all()  # the verified properties leave no sub-area
    assert areas["input_names"].tolist() == ["pos", "vel"]
    # every listed sub-area lies in the property's region
    net = load_network(model)
    problem = [p for p in open_problems(props, 2, 3) if p.name == "centred_stays"][0]
    case = problem.cases[0]
    assert (areas["lo"] >= case.lo.min(axis=0) - 1e-12).all()
    assert (areas["hi"] <= case.hi.max(axis=0) + 1e-12).all()
    # a proven-unsafe sub-area's centre really breaks the property
    proven = areas["proven"]
    if proven.any():
        centre = (areas["lo"][proven][:1] + areas["hi"][proven][:1]) / 2
        assert not case.holds(net.run_onnx(centre))[0]


def test_vnncomp_unsat_and_timeout(cli, model, props, tmp_path):
    out = tmp_path / "result.txt"
    assert cli("check", model, props, "-p", "far_*", "--quiet", "--vnncomp", out).code == 0
    assert out.read_text() == "unsat\n"
    hard = write(tmp_path, "hard.ivs", HARD)
    assert cli("check", model, hard, "--max-depth", "0", "--quiet", "--vnncomp", out).code == 2
    assert out.read_text() == "unknown\n"


# --- VNN-COMP instances with known answers ---------------------------------------------------


@pytest.mark.parametrize(
    "onnx_name, vnnlib_name",
    [
        ("cartpole", "cartpole_case_safe_14"),
        ("cartpole", "cartpole_case_unsafe_36"),
    ],
)
def test_vnncomp_file_matches_ground_truth(cli, tmp_path, onnx_name, vnnlib_name):
    from tests.conftest import require_shared

    root = require_shared("benchmarks", "rl")
    truth = {
        (row["onnx"], row["vnnlib"]): row["expected"]
        for row in csv.DictReader((root / "ground_truth.csv").open())
    }
    model = root / "onnx" / f"{onnx_name}.onnx"
    spec = root / "vnnlib" / f"{vnnlib_name}.vnnlib"
    expected = truth[(f"onnx/{onnx_name}.onnx", f"vnnlib/{vnnlib_name}.vnnlib")]
    out = tmp_path / "result.txt"
    call = cli("check", model, spec, "--quiet", "--timeout", "20", "--vnncomp", out)
    text = out.read_text()
    assert text.splitlines()[0] == expected
    assert call.code == (ExitCode.VIOLATED if expected == "sat" else ExitCode.OK)
    if expected == "sat":
        net = load_network(model)
        values = dict(re.findall(r"\(([XY]_\d+) ([^()\s]+)\)", text))
        x = [float(values[f"X_{i}"]) for i in range(net.n_inputs)]
        y = [float(values[f"Y_{j}"]) for j in range(net.n_outputs)]
        (problem,) = open_problems(spec, net.n_inputs, net.n_outputs)
        out_y = net.run_onnx(np.asarray(x))
        assert np.array_equal(out_y[0], y)
        assert any(
            case.contains(np.asarray(x))[0] and not case.holds(out_y)[0] for case in problem.cases
        )


def test_quickstart_spec_lints_clean_and_is_canonical(cli, props):
    assert cli("lint", props).code == ExitCode.OK
    call = cli("fmt", props)
    assert call.code == ExitCode.OK and call.out == props.read_text()


def test_spec_warnings_are_shown_unless_quiet(cli, model, tmp_path):
    spec = write(
        tmp_path,
        "clip.ivs",
        HEADER + ("property p: pos in [-3, -1.6] and vel in [-0.3, 0.3] => argmax == right\n"),
    )
    call = cli("check", model, spec)
    assert call.code == ExitCode.OK
    assert "clip.ivs:3:13: warning[" in call.err and "clipped" in call.err
    quiet = cli("check", model, spec, "--quiet")
    assert quiet.code == ExitCode.OK and quiet.err == ""
